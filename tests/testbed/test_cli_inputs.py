"""Every program's bad command line ends in one line naming the flag, or the file and the field,
and a non-zero exit — never a traceback, never a hang, never exit 0 (testbed/cli.py).

Each case runs ``python -m testbed.cli PROGRAM ARGS`` as a real child process with a timeout;
all of them are refused before anything starts (no port bound, no console drawn).
"""

from __future__ import annotations

import pytest

from cli_run import mavhil

#: a file that is not text, one that is text but not UTF-8, a folder, nothing
PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe"
LATIN1 = 'name = "caf\xe9"\n'.encode("latin-1")
VEHICLE = ("--vehicle", "udpin:127.0.0.1:0", "--gcs", "udpout:127.0.0.1:9")
LINK = ("--link", "udpout:127.0.0.1:9")
PORTS = ("--vehicle-port", "24540", "--gcs-port", "24551", "--gcs-extra-port", "0")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("inputs")
    (root / "image.toml").write_bytes(PNG)
    (root / "latin1.toml").write_bytes(LATIN1)
    (root / "folder").mkdir()
    (root / "bad.toml").write_text('spin_ms = "fast"\n')
    (root / "typo.toml").write_text('vehicel = "udpin:127.0.0.1:14540"\n')
    for name in ("image.toml", "latin1.toml"):
        (root / name).chmod(0o600)  # as a key file must be: no permission warning
    return {"bin": root / "image.toml", "latin1": root / "latin1.toml", "dir": root / "folder",
            "missing": root / "absent.toml", "nofolder": root / "absent" / "file",
            "badcfg": root / "bad.toml", "typo": root / "typo.toml"}


# (program, arguments, what the one line must name) — {bin} etc. are the files above
CASES = [
    # --config of the two programs that read one
    *[(p, ("--config", "{%s}" % f, *extra), "{%s}: %s:" % (f, field))
      for p, extra in (("sitl", LINK), ("companion", VEHICLE))
      for f, field in (("bin", "toml"), ("latin1", "toml"), ("dir", "config"),
                       ("missing", "config"))],
    ("companion", ("--config", "{badcfg}", *VEHICLE), "{badcfg}: spin_ms: must be"),
    ("companion", ("--config", "{typo}", *VEHICLE), "{typo}: vehicel: unknown key"),
    # --params: a path that can never hold the file (a bad file itself: see below)
    ("companion", ("--params", "{dir}", *VEHICLE), "{dir}: params: is a directory"),
    ("companion", ("--params", "{nofolder}", *VEHICLE), "{nofolder}: params: folder"),
    # --signing-key, every program that takes one
    *[(p, ("--signing-key", "{%s}" % f, *extra), "{%s}: signing key:" % f)
      for p, extra in (("sitl", LINK), ("companion", VEHICLE), ("gcs", ()), ("up", PORTS))
      for f in ("bin", "latin1", "dir", "nofolder")],
    # wall or plant time
    *[(p, (f"--duration-s={v}", *extra), "--duration-s: duration_s: must be")
      for p, extra in (("sitl", LINK), ("companion", VEHICLE))
      for v in ("nan", "inf", "-inf", "-1", "0")],
    # the plant's numbers
    ("sitl", ("--rate", "1e9", *LINK), "--rate: rate: must be ≤ 1000 Hz"),
    ("sitl", ("--rate", "fast", *LINK), "argument --rate: invalid float value"),
    ("sitl", ("--physics-rate", "1e9", *LINK), "--physics-rate: physics_rate: must be ≤"),
    ("sitl", ("--speed", "1e9", *LINK), "--speed: speed: must be ≤ 100"),
    ("sitl", ("--latency-ms", "-5", *LINK), "--latency-ms: latency_ms: must be within"),
    ("sitl", ("--latency-ms", "1e12", *LINK), "--latency-ms: latency_ms: must be within"),
    ("sitl", ("--down-jitter-ms", "nan", *LINK), "--down-jitter-ms: down_jitter_ms:"),
    ("sitl", ("--loss", "2", *LINK), "--loss: loss: must be within [0, 1]"),
    ("sitl", ("--seed", "-1", *LINK), "--seed: seed: must be ≥ 0"),
    ("sitl", ("--link", "udpout:127.0.0.1:70000"), "udpout:127.0.0.1:70000: port 70000"),
    # the companion's
    ("companion", ("--spin-ms", "1e9", *VEHICLE), "--spin-ms: spin_ms:"),
    ("companion", ("--vehicle", "udpin:127.0.0.1:70000"), "udpin:127.0.0.1:70000: port"),
    # the console's
    ("gcs", ("--connect", "udpin:127.0.0.1:70000"), "udpin:127.0.0.1:70000: port"),
    ("gcs", ("--tlog", "{dir}"), "cannot open tlog"),
    # mavhil up: its own flags, and its children's command lines, before anything starts
    ("up", ("--latency-ms", "-5", *PORTS), "argument --latency-ms: must be within"),
    ("up", ("--latency-ms", "nan", *PORTS), "argument --latency-ms: must be a finite"),
    ("up", ("--loss", "2", *PORTS), "argument --loss: must be within [0, 1]"),
    ("up", ("--baud", "-1", *PORTS), "argument --baud: must be within"),
    ("up", ("--seed", "-1", *PORTS), "argument --seed: must be ≥ 0"),
    ("up", ("--vehicle-port", "70000"), "--vehicle-port: vehicle_port: must be a UDP port"),
    ("up", ("--vehicle-port", "14551"), "(14551 is --gcs-port's default: give --gcs-port"),
    ("up", ("--gcs-port", "nan"), "argument --gcs-port: must be an integer"),
    ("up", ("--sitl-arg=--rate=1e9", *PORTS), "--rate: rate: must be ≤ 1000 Hz"),
    ("up", ("--sitl-arg=--no-such-flag", *PORTS), "unrecognized arguments: --no-such-flag"),
    ("up", ("--airframe", "{bin}", *PORTS), "{bin}: toml:"),
    ("up", ("--log-dir", "{bin}", *PORTS), "{bin}: log_dir: {bin} is a file"),
    # scripted flights and sweeps
    *[(p, ("{%s}" % f, *extra), "{%s}: %s:" % (f, field))
      for p, extra in (("fly", ()), ("latency", ("--sweep", "loss=0,0.1")))
      for f, field in (("bin", "toml"), ("latin1", "toml"), ("dir", "scenario"),
                       ("missing", "scenario"))],
    ("fly", ("latency-hover", "--tlog", "{bin}"), "{bin}: tlog: is a file"),
    ("fly", ("latency-hover", "--plot", "{nofolder}"), "{nofolder}: plot: folder"),
    ("latency", ("--sweep", "latency-ms=nan"), "--sweep: latency-ms: must be finite"),
    ("latency", ("--sweep", "loss=0:2:0.1"), "--sweep: loss: must be within [0, 0.99], got"),
    ("latency", ("--sweep", "loss=0,0.1", "--with", "loss=2"), "--with: loss: must be within"),
    ("latency", ("--sweep", "loss=0,0.1", "--with", "latency-ms=1e12"), "--with: latency-ms"),
    ("latency", ("--sweep", "loss=0,0.1", "--unstable-rms", "inf"),
     "argument --unstable-rms: must be a finite"),
    ("latency", ("--sweep", "loss=0,0.1", "--plot", "{nofolder}"), "{nofolder}: plot: folder"),
    # where the results go, checked before the work that makes them (nothing is flown)
    ("log", ("{missing}", "--plot", "{nofolder}"), "{nofolder}: plot: folder"),
    ("log", ("{dir}",), "{dir}: tlog: is a folder: give its tlogs ({dir}/*.tlog)"),
    ("campaign", ("report", "{dir}", "--png", "{nofolder}"), "{nofolder}: png: folder"),
    ("campaign", ("report", "{dir}", "--worst", "-1"), "--worst: worst: must be ≥ 0"),
    ("tune", ("pi4-recovery", "--controller", "pid", "--out", "{nofolder}"),
     "{nofolder}: out: folder"),
    ("tune", ("pi4-recovery", "--controller", "pid", "--method", "Bogus"),
     "--method: method: unknown method 'Bogus'; choose one of Nelder-Mead"),
    ("tune", ("pi4-recovery", "--controller", "pid", "--workers", "0"),
     "--workers: workers: must be ≥ 1"),
]


def _id(case) -> str:
    program, args, _ = case
    return f"{program} {' '.join(args)}".replace("{", "").replace("}", "")[:60]


@pytest.mark.parametrize("program, args, names", CASES, ids=[_id(c) for c in CASES])
def test_a_bad_input_is_one_line_naming_it_and_a_non_zero_exit(files, program, args, names):
    fill = {k: str(v) for k, v in files.items()}
    r = mavhil(program, *(a.format(**fill) for a in args), timeout=60)
    out = r.stdout + r.stderr
    assert "Traceback" not in out, out
    assert r.returncode != 0, out
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("mavhil"), lines[0]
    assert names.format(**fill) in lines[0], lines[0]


def test_an_unknown_program_is_one_line():
    r = mavhil("bogus")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()]
    assert "invalid choice: 'bogus'" in r.stderr


@pytest.mark.parametrize("kind", ["bin", "latin1"])
def test_a_bad_params_file_is_named_and_the_companion_flies_on_defaults(files, tmp_path, kind):
    """A corrupt --params file is a parameter file gone bad (companion/param_file.py): said in
    one line naming the file and the field, the defaults (no last good copy) in force, the
    companion runs; the file itself is left alone (nothing was saved)."""
    path = tmp_path / "params.toml"
    raw = files[kind].read_bytes()
    path.write_bytes(raw)
    r = mavhil("companion", "--params", str(path), *VEHICLE, "--duration-s", "0.3", timeout=60)
    assert "Traceback" not in r.stdout + r.stderr
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines[0].startswith(f"companion: {path}: toml: not a text file"), lines
    assert any("the defaults are in force" in line for line in lines), lines
    assert path.read_bytes() == raw


def test_a_reader_that_goes_away_ends_the_command_quietly():
    """``mavhil modes | head -1``: the pipe closed under the output is exit 141, as a shell
    reports a filter a pipe ended, and no BrokenPipeError traceback."""
    import subprocess
    import sys
    p = subprocess.Popen([sys.executable, "-m", "testbed.cli", "modes"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.close()
    try:
        err = p.stderr.read().decode()
        assert p.wait(timeout=60) == 141, err
    finally:
        p.kill()
        p.wait()
    assert err == ""


def test_a_chart_named_without_a_suffix_is_the_png_the_command_names(tmp_path):
    from testbed.outputs import output_png
    assert output_png(str(tmp_path / "review"), "plot") == str(tmp_path / "review.png")
    assert output_png(str(tmp_path / "r.png"), "plot") == str(tmp_path / "r.png")
