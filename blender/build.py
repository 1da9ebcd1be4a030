"""Builds the cagegen Blender extension: `python blender/build.py OUT [--wheel WHEEL]`.

Run it with a Python that has `bpy` (PyPI `bpy`, Blender as a module) and `maturin`. It builds the
cagegen wheel for this platform from `python/` (maturin, release, abi3), stages the extension
(`__init__.py`, `blender_manifest.toml` with the wheel and its platform added, `wheels/`), and
writes `OUT/cagegen-<version>.zip` with Blender's own builder (`blender_ext.py build`, shipped
inside bpy). `--wheel` bundles an already built wheel instead. Prints the zip's path (alone on stdout;
the tools' output goes to stderr).
"""

import argparse
import glob
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
FILES = ("__init__.py", "blender_manifest.toml")


def blender_ext_path():
    """`blender_ext.py` inside the installed bpy package."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("build.py: no bpy in this Python (pip install bpy)")
    for root in spec.submodule_search_locations:
        found = glob.glob(os.path.join(root, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py"))
        if found:
            return found[0]
    sys.exit("build.py: blender_ext.py not found in the bpy package")


def build_wheel(out_dir):
    """Builds the cagegen wheel into `out_dir` with maturin; its path."""
    manifest = os.path.join(REPO, "python", "Cargo.toml")
    if not os.path.exists(manifest):
        sys.exit(f"build.py: {manifest} does not exist (the Python package is needed)")
    subprocess.run([sys.executable, "-m", "maturin", "build", "--release", "--manifest-path", manifest,
                    "--interpreter", sys.executable, "--out", out_dir], check=True, stdout=sys.stderr)
    wheels = glob.glob(os.path.join(out_dir, "cagegen-*.whl"))
    if len(wheels) != 1:
        sys.exit(f"build.py: expected one wheel from maturin, found {wheels}")
    return wheels[0]


def blender_platforms(blender_ext, wheel):
    """Blender's platform names for the wheel's platform tag (e.g. `linux-x64`)."""
    spec = importlib.util.spec_from_file_location("blender_ext", blender_ext)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    tag = os.path.basename(wheel)[:-len(".whl")].split("-")[-1]
    return sorted({p for t in tag.split(".") for p in module.blender_platforms_from_wheel_platform(t)})


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="folder for the extension zip")
    parser.add_argument("--wheel", help="bundle this cagegen wheel instead of building one")
    args = parser.parse_args()
    blender_ext = blender_ext_path()
    os.makedirs(args.out, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cagegen-ext-") as tmp:
        stage = os.path.join(tmp, "cagegen")
        os.makedirs(os.path.join(stage, "wheels"))
        wheel = args.wheel or build_wheel(os.path.join(tmp, "wheel"))
        shutil.copy(wheel, os.path.join(stage, "wheels"))
        for name in FILES:
            shutil.copy(os.path.join(HERE, name), stage)
        platforms = blender_platforms(blender_ext, wheel)
        with open(os.path.join(stage, "blender_manifest.toml"), "a", encoding="utf-8") as f:
            f.write(f'\nwheels = ["./wheels/{os.path.basename(wheel)}"]\n')
            f.write("platforms = [{}]\n".format(", ".join(f'"{p}"' for p in platforms)))
        with open(os.path.join(HERE, "blender_manifest.toml"), "rb") as f:
            manifest = tomllib.load(f)
        zip_path = os.path.join(os.path.abspath(args.out), f"{manifest['id']}-{manifest['version']}.zip")
        subprocess.run([sys.executable, blender_ext, "build", "--source-dir", stage,
                        "--output-filepath", zip_path], check=True, stdout=sys.stderr)
    print(zip_path)


if __name__ == "__main__":
    main()
