# PyInstaller one-folder spec of the Raycal desktop bundle: `make installer`, or
#   pyinstaller --noconfirm --distpath dist --workpath build/pyinstaller installer/raycal.spec
# from the repository root; the bundle is dist/raycal/ (run dist/raycal/raycal).
# The same spec builds on Windows and macOS (installer/README.md says what differs).
import sys
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files, collect_submodules

ROOT = Path(SPECPATH).parent  # noqa: F821 (SPECPATH is set by PyInstaller)
sys.path.insert(0, str(ROOT))  # the source tree's packages, not an installed copy

# the sub-commands are imported by name (app.cli), so no analysis can see them
hidden = collect_submodules("app") + collect_submodules("core") + collect_submodules("widgets")
# every bundled file (the demo's make_pair.py included), found through importlib.resources
datas = collect_data_files("resources", include_py_files=True, excludes=["**/__pycache__"])
datas += [(str(ROOT / "installer" / "linux" / "raycal.desktop"), "."),
          (str(ROOT / "resources" / "icons" / "raycal.svg"), ".")]

a = Analysis(  # noqa: F821
    [str(ROOT / "installer" / "raycal_entry.py")],
    pathex=[str(ROOT)],
    datas=datas,
    hiddenimports=hidden + ["resources"],
    excludes=["tkinter", "IPython", "pytest", "hypothesis", "PySide6.QtWebEngineCore"],
    noarchive=False,
)
pyz = PYZ(a.pure)  # noqa: F821
icon = {"win32": ROOT / "installer" / "windows" / "raycal.ico",
        "darwin": ROOT / "installer" / "macos" / "raycal.icns"}.get(sys.platform)
exe = EXE(  # noqa: F821
    pyz, a.scripts, [],
    exclude_binaries=True,
    name="raycal",
    console=True,  # the command line works from the same executable; see README for a GUI-only build
    icon=str(icon) if icon and icon.is_file() else None,
)
coll = COLLECT(exe, a.binaries, a.datas, strip=False, upx=False, name="raycal")  # noqa: F821
if sys.platform == "darwin":
    app = BUNDLE(coll, name="Raycal.app", icon=str(icon) if icon and icon.is_file() else None,  # noqa: F821
                 bundle_identifier="org.raycal.Raycal")
