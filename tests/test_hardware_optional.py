"""The project without the [hardware] extra: everything but `hardware build` imports and runs, and `hardware build`
says what to install in one line."""

from __future__ import annotations

import subprocess
import sys
import textwrap

BLOCK_CAD = textwrap.dedent("""
    import importlib.abc, sys

    class NoCad(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("build123d", "OCP", "cadquery", "trimesh", "manifold3d"):
                raise ImportError(f"No module named {name!r} (blocked: the hardware extra is not installed)")
            return None

    sys.meta_path.insert(0, NoCad())
""")


def run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCK_CAD + textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300)  # fmt: skip


def test_mount_pose_and_phone_table_need_no_cad_kernel():
    r = run("""
        import hardware, hardware.design, hardware.phones, hardware.cli, hardware.calibration
        from hardware import DOBBE_MOUNT, IPHONE_SIZE, MOUNTS, IPhoneMount, phone_body_pose
        assert MOUNTS["stretch2"].xyz == (0.0, -0.09, 0.047), MOUNTS  # the original's camera joint
        assert DOBBE_MOUNT == MOUNTS["stretch3"], DOBBE_MOUNT
        assert "build123d" not in sys.modules and "trimesh" not in sys.modules
        print("ok", len(hardware.phones.PHONES))
    """)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["ok", "12"]


def test_hardware_build_without_the_extra_says_what_to_install(tmp_path):
    r = run(f"""
        from hardware.cli import main
        sys.exit(main(["build", "--phone", "iPhone 15 Pro", "--out", {str(tmp_path / "parts")!r}]))
    """)
    assert r.returncode == 2
    assert (
        r.stderr.strip()
        .splitlines()[-1]
        .startswith('hardware build: the CAD parts need the hardware extra: pip install -e ".[hardware]"')
    )
    assert not (tmp_path / "parts").exists()


def test_hardware_phones_lists_the_table():
    r = run("""
        from hardware.cli import main
        sys.exit(main(["phones"]))
    """)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 12 and lines[0].startswith("iPhone 12 Pro ") and "146.7 x  71.5 x  7.40 mm" in lines[0]
    assert any("(default)" in line for line in lines)
