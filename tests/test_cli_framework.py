import subprocess
import sys


def test_ldv_help_lists_subcommands():
    out = subprocess.run([sys.executable, "-m", "nav.cli", "--help"], capture_output=True,
                         text=True, check=True).stdout
    for word in ("process", "simulate", "calibrate", "plot"):
        assert word in out


def test_bad_input_exits_2_with_one_line(tmp_path):
    missing = tmp_path / "nope.json"
    r = subprocess.run([sys.executable, "-c",
                        "import sys; from ldvsig.cli import run; from ldvsig.errors import InputError\n"
                        "def reg(sub, groups):\n"
                        "    p = sub.add_parser('x'); p.set_defaults(func=lambda a: "
                        "(_ for _ in ()).throw(InputError('bad', path='f.h5', field='/a', value=3)))\n"
                        "sys.exit(run(['x'], [reg]))"], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["ldv: error: f.h5: /a: bad (got 3)"]
    assert not missing.exists()
