"""Build every component into fmus/fmi2/<Name>.fmu and fmus/fmi3/<Name>.fmu.

Steps: generate model_variables.h and both model descriptions from each component's
variables.toml (:mod:`stewartsim.build.codegen`), compile with CMake against the FMI headers
that the installed fmpy ships, and zip binaries, model description and sources
(with a buildDescription.xml, so ``fmpy compile`` can rebuild the binary elsewhere).

A component links its model.c, the FMI layer (components/common/fmi) and the files of its
``[model] sources`` only (:func:`component_files`; e.g. the kinematics models link
common/kinematics/platform.c, the drives nothing else). Those, with every header they
include, are what its FMU's sources/ holds; CMake reads the list from
``build/gen/<Name>/sources.cmake``, written here, and links with ``--no-undefined``, so a
source missing from the list fails the build instead of the FMU's loading.

A component's ``[[variant]]`` tables (see :mod:`stewartsim.build.codegen`) are components of
their own here: each is generated with its substituted units, compiled from its base
folder's model.c and sources and packed like any FMU, with the base folder's README.

An instrumented build (``--cflags``, e.g. ``"-fsanitize=address,undefined
-fno-omit-frame-pointer -g"`` for the fuzzer of ``make fuzz``) adds its flags to CMake's
compile and shared-library link flags; give it its own ``--build-dir`` and ``--out-dir``
(the FMUs then go to ``<out-dir>/fmi2`` and ``<out-dir>/fmi3``, never over fmus/).
Without those options the build is the default one, unchanged.

Run as ``stewartsim build`` or ``python -m stewartsim.build.fmubuild``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from stewartsim.build import codegen
from stewartsim.paths import ROOT as _ROOT, fmu_path

__all__ = ["ROOT", "EFFECTS_FILE", "fmi_headers", "component_names", "variant_bases", "component_source",
           "component_files", "build", "fmu_path", "main"]

#: the checkout this package lives in (components/, CMakeLists.txt, fmus/)
ROOT = _ROOT

_BINARY_DIR = {2: "linux64", 3: "x86_64-linux"}

#: where an FMU holds the effect marks of its variables.toml (:func:`stewartsim.build.codegen.effect_marks`)
EFFECTS_FILE = "extra/org.stewartsim/effects.json"


def fmi_headers() -> Path:
    """The folder of fmi2Functions.h / fmi3Functions.h inside the installed fmpy."""
    import fmpy
    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi3Functions.h").exists():
        raise FileNotFoundError(f"fmpy at {path.parent} ships no FMI headers in c-code/")
    return path


def _folders(root: Path) -> list[str]:
    return sorted(p.parent.name for p in (root / "components").glob("*/variables.toml"))


def variant_bases(root: Path = ROOT) -> dict[str, str]:
    """Variant name -> the folder of components/ whose variables.toml declares it.

    Raises
    ------
    ValueError
        When a variant's name is that of a component folder or of another folder's variant.
    """
    folders = _folders(root)
    bases: dict[str, str] = {}
    for folder in folders:
        for v in codegen.variants(root / "components" / folder):
            clash = "a component folder" if v.name in folders else (
                f"a variant of {bases[v.name]}" if v.name in bases else None)
            if clash:
                raise ValueError(f"components/{folder}/variables.toml: variant {v.name!r} "
                                 f"has the name of {clash}")
            bases[v.name] = folder
    return bases


def component_names(root: Path = ROOT) -> list[str]:
    """Folders of components/ that hold a variables.toml, and their variants; sorted."""
    return sorted(_folders(root) + list(variant_bases(root)))


def component_source(name: str, root: Path = ROOT) -> tuple[Path, str | None]:
    """The folder of component ``name`` and the variant it is (None for the folder's model).

    ``codegen.load_component(*component_source(name))`` loads any name of
    :func:`component_names`.
    """
    bases = variant_bases(root)
    if name in bases:
        return root / "components" / bases[name], name
    if name not in _folders(root):
        raise ValueError(f"unknown component {name!r}; components/ has {component_names(root)}")
    return root / "components" / name, None


#: the FMI layer every component links (fmi2_api.c into the FMI 2.0 binary, fmi3_api.c into 3.0)
_FMI_LAYER = ("fmi_common.c", "fmi2_api.c", "fmi3_api.c")
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)
#: generated into build/gen/<Name>/ (not a file of the checkout)
_GENERATED = "model_variables.h"


def _include_dirs(comp: codegen.Component, root: Path) -> list[Path]:
    """The folders besides the including file's own that a quoted #include searches, in
    CMake's order: the FMI layer, then the folders of the declared sources."""
    dirs = [(root / "components" / "common" / "fmi").resolve()]
    for s in comp.sources:
        if s.parent.resolve() not in dirs:
            dirs.append(s.parent.resolve())
    return dirs


def component_files(comp: codegen.Component, root: Path = ROOT) -> dict[str, Path]:
    """What component ``comp`` compiles and packs: FMU sources/ name -> file of the checkout.

    model.c, the FMI layer, the ``[model] sources`` of its variables.toml and every header
    these include (found as the compiler finds them; model_variables.h and the FMI
    standard's headers are not files of the checkout).

    Raises
    ------
    ValueError
        For an included header that none of the include folders holds (declare the source
        beside it), or two files of one name (sources/ is flat).
    """
    root = Path(root).resolve()
    layer = root / "components" / "common" / "fmi"
    files = [p.resolve() for p in (comp.folder / "model.c", *(layer / f for f in _FMI_LAYER),
                                   *comp.sources)]
    dirs = _include_dirs(comp, root)
    standard = {p.name for p in fmi_headers().glob("*.h")}
    out: dict[str, Path] = {}
    todo = list(files)
    while todo:
        path = todo.pop(0)
        if out.get(path.name, path) != path:
            raise ValueError(f"{comp.name}: two files named {path.name} ({out[path.name]}, {path}); "
                             "an FMU's sources/ is flat")
        if path.name in out:
            continue
        out[path.name] = path
        for name in _INCLUDE.findall(path.read_text()):
            if name == _GENERATED or name in standard:
                continue
            found = next((d / name for d in (path.parent, *dirs) if (d / name).is_file()), None)
            if found is None:
                raise ValueError(
                    f"{path.relative_to(root)} includes {name!r}, which none of "
                    f"{[str(d.relative_to(root)) for d in (path.parent, *dirs)]} holds: add the "
                    f"source beside it to [model] sources of {comp.folder.name}/variables.toml")
            todo.append(found.resolve())
    return dict(sorted(out.items(), key=lambda kv: (kv[0] != "model.c", kv[0])))


def _sources_cmake(comp: codegen.Component, root: Path) -> str:
    """build/gen/<Name>/sources.cmake: the model's C files and include folders for CMake."""
    def cmake_list(paths) -> str:
        return '"' + ";".join(p.as_posix() for p in paths) + '"'
    sources = [(comp.folder / "model.c").resolve(), *(s for s in comp.sources if s.suffix == ".c")]
    return (f"# Generated from components/{comp.folder.name}/variables.toml by "
            "stewartsim.build.fmubuild: do not edit.\n"
            f"set(MODEL_SOURCES {cmake_list(sources)})\n"
            f"set(MODEL_INCLUDE_DIRS {cmake_list(_include_dirs(comp, root)[1:])})\n")


def _write_if_changed(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _reproducible_writer(z: zipfile.ZipFile):
    """``put(name, data)`` with a fixed timestamp and mode, so the same files give the same
    FMU bytes (and SHA-256 in result side files) on every build."""
    def put(name: str, data) -> None:
        info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        info.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
        z.writestr(info, data)
    return put


def build(names: list[str] | None = None, root: Path = ROOT, build_dir: Path | None = None,
          jobs: int | None = None, quiet: bool = False, cflags: str | None = None,
          out_dir: Path | None = None) -> list[Path]:
    """Generate, compile and package components; return the FMU paths written.

    Parameters
    ----------
    names : list of str, optional
        Components to build (default: all of them).
    root : Path
        The checkout (holds components/ and CMakeLists.txt).
    build_dir : Path, optional
        CMake build folder (default root/build).
    jobs : int, optional
        Parallel compile jobs (default: number of cores).
    cflags : str, optional
        Extra compiler flags, also given to the linker of the FMU binaries (an
        instrumented build); needs a ``build_dir`` of its own (CMake caches flags) and an
        ``out_dir`` (the FMUs must not replace those of fmus/).
    out_dir : Path, optional
        Write the FMUs to ``out_dir/fmi2`` and ``out_dir/fmi3`` (default: root/fmus).
    """
    all_names = component_names(root)
    names = names or all_names
    unknown = sorted(set(names) - set(all_names))
    if unknown:
        raise ValueError(f"unknown component(s) {unknown}; components/ has {all_names}")
    if cflags and (build_dir is None or out_dir is None):
        raise ValueError("an instrumented build (cflags) needs its own build_dir and out_dir")
    build_dir = Path(build_dir or root / "build")
    gen_dir = build_dir / "gen"
    comps = {}
    for name in names:
        folder, variant = component_source(name, root)
        comp = codegen.load_component(folder, variant)
        sources = component_files(comp, root)
        extra = b"".join(p.read_bytes() for p in sources.values())
        token = codegen.instantiation_token(comp, extra)
        _write_if_changed(gen_dir / name / "model_variables.h", codegen.generate_header(comp, token))
        _write_if_changed(gen_dir / name / "sources.cmake", _sources_cmake(comp, root))
        comps[name] = (comp, token, sources, folder)

    out = None if not quiet else subprocess.DEVNULL
    # the compile flags go after the project's own optimisation flags too (FMU_EXTRA_FLAGS,
    # a CMake list), so that an instrumented build's -O0 wins over -O3
    flags = [f"-DCMAKE_C_FLAGS={cflags}", f"-DCMAKE_SHARED_LINKER_FLAGS={cflags}",
             f"-DCMAKE_EXE_LINKER_FLAGS={cflags}",
             f"-DFMU_EXTRA_FLAGS={';'.join(shlex.split(cflags))}"] if cflags else []
    subprocess.run(["cmake", "-S", str(root), "-B", str(build_dir),
                    f"-DFMI_HEADERS={fmi_headers()}", f"-DGEN_DIR={gen_dir}",
                    f"-DCOMPONENTS={';'.join(names)}", "-DCMAKE_BUILD_TYPE=Release", *flags],
                   check=True, stdout=out)
    subprocess.run(["cmake", "--build", str(build_dir), "-j", str(jobs or os.cpu_count() or 2)],
                   check=True, stdout=out)

    written = []
    for name, (comp, token, sources, folder) in comps.items():
        for version in (2, 3):
            src_names = sorted(s for s in sources if not s.startswith(f"fmi{5 - version}_api"))
            md = codegen.model_description_xml(comp, version, token, src_names)
            bd = codegen.build_description_xml(comp, src_names)
            binary = build_dir / f"fmi{version}" / name / f"{name}.so"
            path = (fmu_path(name, version, root) if out_dir is None
                    else Path(out_dir) / f"fmi{version}" / f"{name}.fmu")
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".fmu.tmp")
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
                put = _reproducible_writer(z)
                put("modelDescription.xml", md)
                put(f"binaries/{_BINARY_DIR[version]}/{name}.so", binary.read_bytes())
                for s in src_names:
                    put(f"sources/{s}", sources[s].read_bytes())
                put("sources/model_variables.h", (gen_dir / name / "model_variables.h").read_bytes())
                put("sources/buildDescription.xml", bd)
                if comp.marks:  # the effect marks, for a diagnosis that has only the FMU
                    put(EFFECTS_FILE, json.dumps(codegen.effect_marks(comp), indent=1, sort_keys=True) + "\n")
                readme = folder / "README.md"
                if readme.exists():
                    put("documentation/README.md", readme.read_bytes())
            os.replace(tmp, path)
            written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="stewartsim build",
        description="Generate, compile and package the components as FMI 2.0 and 3.0 "
                    "co-simulation FMUs into fmus/fmi2 and fmus/fmi3.")
    parser.add_argument("components", nargs="*", help="component names (default: all)")
    parser.add_argument("--jobs", "-j", type=int, help="parallel compile jobs")
    parser.add_argument("--quiet", "-q", action="store_true", help="hide CMake's output")
    parser.add_argument("--build-dir", type=Path, help="CMake build folder (default: build/)")
    parser.add_argument("--cflags", metavar="FLAGS",
                        help="extra compile and link flags, e.g. '-fsanitize=address,undefined "
                             "-fno-omit-frame-pointer -g' (needs --build-dir and --out-dir)")
    parser.add_argument("--out-dir", type=Path, metavar="DIR",
                        help="write the FMUs to DIR/fmi2 and DIR/fmi3 (default: fmus/)")
    args = parser.parse_args(argv)
    if args.cflags and (args.build_dir is None or args.out_dir is None):
        parser.error("--cflags needs its own --build-dir and --out-dir")
    if shutil.which("cmake") is None:
        print("error: cmake is not on PATH", file=sys.stderr)
        return 2
    for path in build(args.components or None, build_dir=args.build_dir, jobs=args.jobs,
                      quiet=args.quiet, cflags=args.cflags, out_dir=args.out_dir):
        print(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
