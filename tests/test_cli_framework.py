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


def _ldv(*argv, env=None):
    import os

    return subprocess.run([sys.executable, "-m", "nav.cli", *map(str, argv)],
                          capture_output=True, text=True, env=dict(os.environ, **(env or {})))


def test_version_and_one_line_usage_errors():
    import ldvsig

    r = _ldv("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"ldv {ldvsig.__version__}"
    r = _ldv("demo", "--seed", "-1", "-o", "x")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "ldv: error: argument --seed: seed must be >= 0: -1 (see ldv demo --help)"]


def test_negative_numbers_are_values(tmp_path):
    r = _ldv("simulate", "capture", "-o", tmp_path / "c.h5", "--sample-rate", "-2e6")
    assert r.returncode == 2
    line, = r.stderr.strip().splitlines()
    assert "expected one argument" not in line
    assert "argument --sample-rate: must be > 0: -2e6" in line
    assert list(tmp_path.iterdir()) == []


def test_quiet_and_progress_policy(tmp_path):
    argv = ("simulate", "capture", "-o", tmp_path / "c.h5", "--duration", "0.2",
            "--sample-rate", "1e6", "--speed", "2")
    r = _ldv(*argv)                               # stderr is a pipe: no bar
    assert r.returncode == 0 and "%|" not in r.stderr and "wrote" in r.stdout
    r = _ldv(*argv, "--progress")                 # asked for: a bar even in a pipe
    assert r.returncode == 0 and "%|" in r.stderr
    r = _ldv(*argv, "--progress", env={"TQDM_DISABLE": "1"})
    assert r.returncode == 0 and "%|" not in r.stderr
    r = _ldv("--quiet", *argv, "--progress")
    assert r.returncode == 0 and r.stdout == "" and r.stderr == ""
    r = _ldv(*argv, "-q")
    assert r.returncode == 0 and r.stdout == ""


def test_every_option_has_help_and_default_shown():
    import argparse

    import calib.cli
    import ldvsig.cli
    import nav.cli

    seen = {}

    def grab(sub, groups):
        seen["sub"] = sub
    ldvsig.cli.build_parser([ldvsig.cli.register, calib.cli.register, nav.cli.register, grab])
    missing, nodefault = [], []
    for leaf in ldvsig.cli._leaves_of(seen["sub"]):
        fmt = leaf._get_formatter()
        for a in leaf._actions:
            if not a.option_strings or isinstance(a, argparse._HelpAction):
                continue
            if not a.help:
                missing.append(f"{leaf.prog} {a.option_strings[0]}")
            elif a.nargs != 0 and a.default not in (None, False, argparse.SUPPRESS, []) and \
                    "default" not in fmt._get_help_string(a).lower() and \
                    f"({a.default})" not in a.help:
                nodefault.append(f"{leaf.prog} {a.option_strings[0]}")
    assert missing == [] and nodefault == [], (missing, nodefault)


SWALLOWED = textwrap.dedent("""
    import os, signal, sys, weakref
    from ldvsig.atomic import atomic_path
    from ldvsig.cli import run

    class Holder:
        pass

    def work(args):
        # SIGTERM arrives while Python runs a weakref callback: the handler's
        # exception is printed as "Exception ignored" and lost
        h = Holder()
        weakref.finalize(h, os.kill, os.getpid(), signal.SIGTERM)
        del h
        with atomic_path(args.out) as tmp:
            tmp.write_text("result")

    def reg(sub, groups):
        p = sub.add_parser("x")
        p.add_argument("out")
        p.set_defaults(func=work)

    sys.exit(run(["x", sys.argv[1]], [reg]))
""")


def test_signal_swallowed_by_a_finaliser_still_stops_the_command(tmp_path):
    out = tmp_path / "r.txt"
    r = subprocess.run([sys.executable, "-c", SWALLOWED, str(out)], capture_output=True,
                       text=True)
    assert r.returncode == 143, r.stderr
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines() == [
        "ldv: terminated (SIGTERM); nothing half-written left behind"]
    assert list(tmp_path.iterdir()) == []


PRINTER = textwrap.dedent("""
    import sys
    from ldvsig.atomic import atomic_path
    from ldvsig.cli import run

    def work(args):
        with atomic_path(args.out) as tmp:          # a file half written when the pipe breaks
            open(tmp, "w").write("partial")
            for i in range(10**6):
                print(f"line {i}")

    def reg(sub, groups):
        p = sub.add_parser("x")
        p.add_argument("out")
        p.set_defaults(func=work)

    sys.exit(run(["x", sys.argv[1]], [reg]))
""")


def test_stdout_closed_early_exits_141_quietly(tmp_path):
    """``ldv CMD | head``: a reader that goes away ends any command with 141 (SIGPIPE's
    status in the shell), nothing on stderr, and no half-written output left."""
    p = subprocess.Popen([sys.executable, "-c", PRINTER, str(tmp_path / "r.txt")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout.readline() == b"line 0\n"
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141
    assert err == ""
    assert list(tmp_path.iterdir()) == []

