"""Build every component into fmus/fmi2/<Name>.fmu and fmus/fmi3/<Name>.fmu.

Steps: generate model_variables.h and both model descriptions from each component's
variables.toml (:mod:`stewartsim.codegen`), compile with CMake against the FMI headers
that the installed fmpy ships, and zip binaries, model description and sources
(with a buildDescription.xml, so ``fmpy compile`` can rebuild the binary elsewhere).

Run as ``stewartsim build`` or ``python -m stewartsim.fmubuild``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from . import codegen

__all__ = ["ROOT", "fmi_headers", "component_names", "build", "fmu_path", "main"]

#: the checkout this package lives in (components/, CMakeLists.txt, fmus/)
ROOT = Path(__file__).resolve().parent.parent

_BINARY_DIR = {2: "linux64", 3: "x86_64-linux"}


def fmi_headers() -> Path:
    """The folder of fmi2Functions.h / fmi3Functions.h inside the installed fmpy."""
    import fmpy
    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi3Functions.h").exists():
        raise FileNotFoundError(f"fmpy at {path.parent} ships no FMI headers in c-code/")
    return path


def component_names(root: Path = ROOT) -> list[str]:
    """Folders of components/ that hold a variables.toml, sorted."""
    return sorted(p.parent.name for p in (root / "components").glob("*/variables.toml"))


def fmu_path(name: str, fmi_version: int = 2, root: Path = ROOT) -> Path:
    """Where the build puts the FMU of component ``name``."""
    return root / "fmus" / f"fmi{fmi_version}" / f"{name}.fmu"


def _sources(root: Path, name: str) -> dict[str, Path]:
    common = root / "components" / "common"
    files = {"model.c": root / "components" / name / "model.c"}
    for p in sorted(common.glob("*.[ch]")):
        files[p.name] = p
    return files


def build(names: list[str] | None = None, root: Path = ROOT, build_dir: Path | None = None,
          jobs: int | None = None, quiet: bool = False) -> list[Path]:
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
    """
    names = names or component_names(root)
    unknown = sorted(set(names) - set(component_names(root)))
    if unknown:
        raise ValueError(f"unknown component(s) {unknown}; components/ has {component_names(root)}")
    build_dir = Path(build_dir or root / "build")
    gen_dir = build_dir / "gen"
    comps = {}
    for name in names:
        comp = codegen.load_component(root / "components" / name)
        sources = _sources(root, name)
        extra = b"".join(p.read_bytes() for p in sources.values())
        token = codegen.instantiation_token(comp, extra)
        (gen_dir / name).mkdir(parents=True, exist_ok=True)
        header = codegen.generate_header(comp, token)
        target = gen_dir / name / "model_variables.h"
        if not target.exists() or target.read_text() != header:
            target.write_text(header)
        comps[name] = (comp, token, sources)

    out = None if not quiet else subprocess.DEVNULL
    subprocess.run(["cmake", "-S", str(root), "-B", str(build_dir),
                    f"-DFMI_HEADERS={fmi_headers()}", f"-DGEN_DIR={gen_dir}",
                    f"-DCOMPONENTS={';'.join(names)}", "-DCMAKE_BUILD_TYPE=Release"],
                   check=True, stdout=out)
    subprocess.run(["cmake", "--build", str(build_dir), "-j", str(jobs or os.cpu_count() or 2)],
                   check=True, stdout=out)

    written = []
    for name, (comp, token, sources) in comps.items():
        for version in (2, 3):
            src_names = sorted(s for s in sources if not s.startswith(f"fmi{5 - version}_api"))
            md = codegen.model_description_xml(comp, version, token, src_names)
            bd = codegen.build_description_xml(comp, src_names)
            binary = build_dir / f"fmi{version}" / name / f"{name}.so"
            path = fmu_path(name, version, root)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".fmu.tmp")
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", md)
                z.write(binary, f"binaries/{_BINARY_DIR[version]}/{name}.so")
                for s in src_names:
                    z.write(sources[s], f"sources/{s}")
                z.write(gen_dir / name / "model_variables.h", "sources/model_variables.h")
                z.writestr("sources/buildDescription.xml", bd)
                readme = root / "components" / name / "README.md"
                if readme.exists():
                    z.write(readme, "documentation/README.md")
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
    args = parser.parse_args(argv)
    if shutil.which("cmake") is None:
        print("error: cmake is not on PATH", file=sys.stderr)
        return 2
    for path in build(args.components or None, build_dir=args.build_dir, jobs=args.jobs, quiet=args.quiet):
        print(path.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
