import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import sys
    from ldvsig.cli import run
    from ldvsig.errors import InputError

    def fail(args):
        raise InputError("bad", path="f.h5", field="/a", value=3)

    def reg(sub, groups):
        sub.add_parser("x").set_defaults(func=fail)

    sys.exit(run(["x"], [reg]))
""")


def test_ldv_help_lists_subcommands():
    out = subprocess.run([sys.executable, "-m", "nav.cli", "--help"], capture_output=True,
                         text=True, check=True).stdout
    for word in ("process", "simulate", "calibrate", "plot", "navigate", "report", "demo"):
        assert word in out


def test_bad_input_exits_2_with_one_line():
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["ldv: error: f.h5: /a: bad (got 3)"]
