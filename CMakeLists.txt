# Builds every component as an FMI 2.0 and an FMI 3.0 co-simulation binary from one source.
# Normally driven by `stewartsim build` (python -m stewartsim.build.fmubuild), which first
# generates each component's model_variables.h and sources.cmake from its variables.toml into
# GEN_DIR and afterwards packages the binaries into fmus/fmi2/<Name>.fmu and fmus/fmi3/<Name>.fmu.
# The master's native kernel (stewartsim/master/kernel.c) is not built here: `pip install`
# builds it with the package (setup.py).
cmake_minimum_required(VERSION 3.16)
project(stewartsim C)

set(FMI_HEADERS "" CACHE PATH "Folder with fmi2Functions.h and fmi3Functions.h (fmpy's c-code)")
set(GEN_DIR "${CMAKE_BINARY_DIR}/gen" CACHE PATH "Generated model_variables.h and sources.cmake, one folder per component")
set(COMPONENTS "" CACHE STRING "Components to build (folders of components/ and their variants)")

if(NOT EXISTS "${FMI_HEADERS}/fmi3Functions.h")
    message(FATAL_ERROR "FMI_HEADERS=${FMI_HEADERS} does not hold fmi3Functions.h; "
                        "pass -DFMI_HEADERS=<site-packages>/fmpy/c-code")
endif()

set(COMMON ${CMAKE_SOURCE_DIR}/components/common)
set(FMU_OPT_FLAGS -O3 -fno-math-errno)
# flags of an instrumented build (`stewartsim build --cflags`), after FMU_OPT_FLAGS so that
# e.g. its -O0 wins; empty in the normal build
set(FMU_EXTRA_FLAGS "" CACHE STRING "extra compile flags of every FMU target, after the optimisation flags")

foreach(name IN LISTS COMPONENTS)
    # MODEL_SOURCES (model.c and the [model] sources of variables.toml) and MODEL_INCLUDE_DIRS
    set(sources_file ${GEN_DIR}/${name}/sources.cmake)
    if(NOT EXISTS ${sources_file})
        message(FATAL_ERROR "${sources_file} is missing: build with `stewartsim build ${name}`")
    endif()
    include(${sources_file})
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${sources_file})
    foreach(version 2 3)
        set(target ${name}_fmi${version})
        add_library(${target} SHARED ${MODEL_SOURCES}
            ${COMMON}/fmi/fmi_common.c
            ${COMMON}/fmi/fmi${version}_api.c)
        target_include_directories(${target} PRIVATE ${GEN_DIR}/${name} ${COMMON}/fmi ${MODEL_INCLUDE_DIRS}
                                   ${FMI_HEADERS})
        # -O3 -fno-math-errno: portable (no -march) and IEEE semantics kept (no -ffast-math);
        # -fno-math-errno only drops errno setting, so sqrt and friends inline. Checked
        # bit-identical with -O2 on every component's outputs (issue 12).
        target_compile_options(${target} PRIVATE -Wall -Wextra -Werror ${FMU_OPT_FLAGS} ${FMU_EXTRA_FLAGS})
        # every symbol resolved at link time: a source missing from MODEL_SOURCES fails here
        target_link_options(${target} PRIVATE "LINKER:--no-undefined")
        target_link_libraries(${target} PRIVATE m)
        set_target_properties(${target} PROPERTIES
            PREFIX ""
            OUTPUT_NAME ${name}
            C_STANDARD 99
            C_VISIBILITY_PRESET hidden
            LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fmi${version}/${name})
    endforeach()
endforeach()

# The platform kinematics as a plain shared library, for the Jacobian tests (ctypes)
add_library(platform SHARED ${COMMON}/kinematics/platform.c)
target_compile_options(platform PRIVATE -Wall -Wextra -Werror ${FMU_OPT_FLAGS} ${FMU_EXTRA_FLAGS})
target_link_libraries(platform PRIVATE m)
set_target_properties(platform PROPERTIES C_STANDARD 99)

# Native benchmark harness: steps a built FMU binary in a tight loop (benchmarks/)
add_executable(fmu_bench ${CMAKE_SOURCE_DIR}/benchmarks/fmu_bench.c)
target_include_directories(fmu_bench PRIVATE ${FMI_HEADERS})
target_compile_options(fmu_bench PRIVATE -Wall -Wextra -Werror -O2)
target_link_libraries(fmu_bench PRIVATE ${CMAKE_DL_LIBS} m)
set_target_properties(fmu_bench PROPERTIES C_STANDARD 99)
