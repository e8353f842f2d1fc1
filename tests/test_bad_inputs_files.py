"""The bad-input gallery: damaged intermediate files (runs, samples, models), failing file
systems (of `tmmoe simulate` too), output paths, and make's stamps and directories.

Each case goes through the real ``tmmoe`` CLI (or make) and is checked by
``gallery.assert_clear_error``: exit code 2, one line naming the file, row or
column, what is wrong and what to do, no traceback, nothing written. The
messages are in docs/reliability.md.
"""

from __future__ import annotations

import errno
import os
import resource
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gallery import (ROOT, TMMOE, assert_clear_error, env, pickled_lanes,
                     record_message, tmmoe)


@pytest.mark.e2e
def test_a_damaged_run_file_is_named_by_verify_runs(tmp_path):
    from replication import io
    from replication import profiles
    from replication.scheduling import plan, verify

    spec = plan.table1_runs(profiles.get_profile("smoke"))[0]
    files = spec.files(tmp_path / "results")
    files.result.parent.mkdir(parents=True)
    io.write_npz(files.predictions, lon_pred=np.arange(500.0))
    io.write_json(files.history, {"epoch": [1]})
    io.write_json(files.result, {"run": {"kind": "baselines"}, "files": verify.digests(files.result)})
    files.predictions.write_bytes(files.predictions.read_bytes()[:-50])
    assert_clear_error(tmmoe("verify-runs", "--profile", "smoke", "--results-dir", tmp_path / "results"),
                       files.predictions.name, "is damaged or was changed after the run", "`make table1` trains it again")


def test_the_samples_writer_refuses_non_finite_values(tmp_path):
    from replication.errors import InputError
    from replication.processing import samples
    arrays = {"X": np.zeros((2, 30, 3), np.float32), "y_intent": np.zeros(2, np.int64),
              "y_lon": np.zeros((2, 30), np.float32), "y_lat": np.zeros((2, 30), np.float32),
              "recording": np.array(["r", "r"]), "car_id": np.array([7, 8]), "t_end": np.zeros(2)}
    arrays["X"][1, 4, 2] = np.inf
    path = tmp_path / "samples_3s.npz"
    with pytest.raises(InputError) as info:
        samples.write_samples(path, arrays, ["a", "b", "c"], ["g", "g", "g"])
    assert "refusing to write 1 sample(s) with NaN or infinite values in X (first: sample 1, step 4, " \
           "feature 'c', car 8 of 'r')" in info.value.format()
    assert not path.exists() and not list(tmp_path.iterdir())


@pytest.mark.e2e
def test_truncated_samples_file_names_the_file_and_the_command(tmp_path):
    from protocol_fixtures import make_samples
    path = make_samples(tmp_path / "samples_3s.npz", 3, n_vehicles=10, windows=3)
    path.write_bytes(path.read_bytes()[:300])
    r = tmmoe("baselines", "--profile", "smoke", "--duration", "3", "--split", "random", "--fold", "0",
              "--data-dir", tmp_path, "--out", tmp_path / "runs" / "b.json")
    assert_clear_error(r, str(path), "does not load, the file is damaged or incomplete",
                       "delete it and rebuild it with `make data`")
    assert not (tmp_path / "runs").exists()


def test_truncated_keras_file_names_the_file_and_the_command(tmp_path):
    import keras

    from replication import io
    from replication.errors import InputError
    model = keras.Sequential([keras.Input((3,)), keras.layers.Dense(2)])
    path = tmp_path / "m.keras"
    model.save(path)
    path.write_bytes(path.read_bytes()[:-200])
    with pytest.raises(InputError) as info:
        io.load_keras(path, rebuild="`make table1`")
    text = info.value.format()
    assert text.startswith(f"{path}: is not a readable Keras model archive") or \
        text.startswith(f"{path}: is not a complete Keras model archive"), text
    assert "delete it and rebuild it with `make table1`" in text and "File not found" not in text


def test_a_model_with_a_python_lambda_is_refused_as_one_that_could_run_code(tmp_path):
    import keras

    from replication import io
    from replication.errors import InputError
    model = keras.Sequential([keras.Input((3,)), keras.layers.Lambda(lambda x: x * 2)])
    path = tmp_path / "lambda.keras"
    model.save(path)
    with pytest.raises(InputError) as info:
        io.load_keras(path, rebuild="`make table1`")
    text = info.value.format()
    assert text.startswith(f"{path}: holds a Python lambda, which could run any code when loaded; Keras' safe "
                           "mode refused to load it"), text
    assert "rebuild it with `make table1`" in text and "safe_mode=False" in text
    assert "\n" not in text.strip()

# === round two: file-system failures ========================================================
def _read_only_dir(tmp_path: Path):
    """A directory this process cannot write: chmod for a normal user, a read-only tmpfs for root."""
    d = tmp_path / "ro"
    d.mkdir()
    if os.geteuid() != 0:
        d.chmod(0o555)
        return d, lambda: d.chmod(0o755)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("running as root and cannot mount a read-only file system")
    return d, lambda: subprocess.run(["umount", str(d)], check=False)


@pytest.fixture
def read_only(tmp_path):
    d, undo = _read_only_dir(tmp_path)
    yield d
    undo()


@pytest.mark.e2e
def test_read_only_output_directory(source, read_only, tmp_path):
    out = read_only / "out"
    r = tmmoe("data", "--source", source, "--data-dir", out)
    msg = assert_clear_error(r, str(out), f"cannot be created: {read_only}", "choose a writable output "
                             "directory (give another --data-dir)")
    assert "read-only file system" in msg or "not writable (permission denied)" in msg
    src = pickled_lanes(tmp_path / "lanes.npy")
    r = tmmoe("convert-lanes", src, read_only / "lane_markings.csv", "--px-per-ft", "10", "--allow-pickle")
    assert_clear_error(r, str(read_only), "choose a writable output directory")
    assert not list(read_only.iterdir())


def _small_fs(tmp_path: Path, size: str):
    """A tmpfs of ``size`` at TMP/full (skips unless root can mount one); returns it and its unmount."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small file system needs root")
    d = tmp_path / "full"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a small tmpfs here")
    return d, lambda: subprocess.run(["umount", str(d)], check=False)


@pytest.fixture
def full_fs(tmp_path):
    d, undo = _small_fs(tmp_path, "64k")
    yield d
    undo()


@pytest.mark.e2e
def test_full_file_system(source, full_fs):
    out = full_fs / "out"
    r = tmmoe("data", "--source", source, "--data-dir", out)
    assert_clear_error(r, str(out), "could not write the file: no space left on the device",
                       "free some space or choose an output directory on another disk", after_progress=True)
    assert not out.exists()
    assert not list(full_fs.iterdir())


@pytest.mark.e2e
def test_file_size_limit(source, tmp_path):
    """A write that fails half way (here: a 64 kB file-size limit) leaves no file and no directory."""
    out = tmp_path / "out"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))

    r = subprocess.run([str(TMMOE), "data", "--source", str(source), "--data-dir", str(out)], cwd=ROOT,
                       capture_output=True, text=True, env=env(), timeout=120, preexec_fn=limit)
    assert_clear_error(r, str(out), "could not write the file: the file exceeds the allowed file size",
                       after_progress=True)
    assert not out.exists()


# --- tmmoe simulate on a failing disk: SUMO exits 0 when it cannot write its output ------------
SIM = ("--minutes", "0.2")


@pytest.mark.e2e
def test_simulate_on_a_full_file_system(full_fs):
    """SUMO's cut-off output is recognised (not read as "no vehicle"); --out is removed again."""
    out = full_fs / "out"
    r = tmmoe("simulate", "--out", out, *SIM)
    assert_clear_error(r, f"{out}: could not write SUMO's output (fcd.csv): no space left on the device",
                       "free some space or choose an output directory on another disk")
    assert not list(full_fs.iterdir())


@pytest.mark.e2e
def test_simulate_fills_the_disk_with_its_output_files(tmp_path):
    """Room for SUMO's output but not for the surrogate's files: no partial file, no --out."""
    d, undo = _small_fs(tmp_path, "3m")
    try:
        out = d / "out"
        r = tmmoe("simulate", "--out", out, *SIM)
        assert_clear_error(r, f"{out / 'freewayb_surrogate.csv'}: could not write the file: no space left on "
                           "the device", "free some space or choose an output directory on another disk")
        assert not list(d.iterdir())
    finally:
        undo()


@pytest.mark.e2e
def test_simulate_under_a_file_size_limit(tmp_path):
    """SUMO under a 64 kB file-size limit: named as such; the directories it made are removed."""
    out = tmp_path / "new" / "out"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))

    r = subprocess.run([str(TMMOE), "simulate", "--out", str(out), *SIM], cwd=ROOT, capture_output=True,
                       text=True, env=env(), timeout=120, preexec_fn=limit)
    assert_clear_error(r, f"{out}: could not write SUMO's output (fcd.csv): the file exceeds the allowed "
                       "file size", "raise the file-size limit (ulimit -f)")
    assert not (tmp_path / "new").exists()


def _cli(capsys, *args) -> subprocess.CompletedProcess:
    """``tmmoe ARGS`` in this process (so that a test can make a write fail), as a CompletedProcess."""
    from replication import cli
    rc = cli.main([str(a) for a in args])
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(args, rc, captured.out, captured.err)


@pytest.mark.e2e
def test_simulate_with_sumo_output_cut_short(tmp_path, monkeypatch, capsys):
    """Without root: SUMO's output cut short (as a full disk or a quota leaves it) is named, not read."""
    real_run = subprocess.run

    def run(cmd, **kwargs):
        proc = real_run(cmd, **kwargs)
        if Path(cmd[0]).name.startswith("sumo"):
            fcd = Path(kwargs["cwd"]) / "fcd.csv"
            data = fcd.read_bytes()
            keep = len(data) // 2
            fcd.write_bytes(data[:keep - (data[keep - 1:keep] == b"\n")])
        return proc

    monkeypatch.setattr(subprocess, "run", run)
    out = tmp_path / "out"
    assert_clear_error(_cli(capsys, "simulate", "--out", out, *SIM),
                       f"{out}: could not write SUMO's output (fcd.csv): the file is incomplete (its last line "
                       "is cut off)", "check the disk (free space, quota)")
    assert not out.exists()


def test_simulate_when_a_sumo_tool_fails(tmp_path, monkeypatch, capsys):
    """A SUMO tool that exits non-zero for another reason: its last message in one line, nothing left."""
    real_run = subprocess.run

    def run(cmd, **kwargs):
        if Path(cmd[0]).name.startswith("netconvert"):
            return subprocess.CompletedProcess(cmd, 3, "", "Warning: x\nError: could not load road.edg.xml\n\n")
        return real_run(cmd, **kwargs)

    monkeypatch.setattr(subprocess, "run", run)
    out = tmp_path / "out"
    assert_clear_error(_cli(capsys, "simulate", "--out", out, *SIM),
                       f"{out}: netconvert failed with exit code 3 (Error: could not load road.edg.xml)",
                       "check the SUMO installation")
    assert not out.exists()


@pytest.mark.e2e
def test_simulate_failing_to_write_keeps_an_older_surrogate_whole(tmp_path, monkeypatch, capsys):
    """The three files are renamed only when all are written: a failure changes none of the old ones."""
    from replication.data import surrogate
    out = tmp_path / "out"
    out.mkdir()
    names = (surrogate.TRAJECTORY_FILE, surrogate.LANE_FILE, surrogate.SETTINGS_FILE)
    for name in names:
        (out / name).write_text(f"old {name}\n")

    def full(self, path, *args, **kwargs):
        Path(path).write_text("part")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(pd.DataFrame, "to_csv", full)          # the lane markings, the second file
    assert_clear_error(_cli(capsys, "simulate", "--out", out, *SIM),
                       f"{out / surrogate.LANE_FILE}: could not write the file: no space left on the device",
                       "free some space or choose an output directory on another disk")
    assert sorted(p.name for p in out.iterdir()) == sorted(names)
    assert all((out / name).read_text() == f"old {name}\n" for name in names)


@pytest.mark.e2e
def test_output_paths_taken_by_a_file_or_a_directory(source, tmp_path):
    taken = tmp_path / "afile"
    taken.write_text("")
    assert_clear_error(tmmoe("data", "--source", source, "--data-dir", taken), str(taken),
                       "is a file, not a directory", "give another --data-dir")
    assert_clear_error(tmmoe("data", "--source", source, "--data-dir", taken / "sub"), str(taken / "sub"),
                       f"cannot be created: {taken} is a file, not a directory")
    out = tmp_path / "out"
    (out / "samples_6s.npz").mkdir(parents=True)
    assert_clear_error(tmmoe("data", "--source", source, "--data-dir", out), str(out / "samples_6s.npz"),
                       "is a directory, where this command writes a file of that name")
    assert sorted(p.name for p in out.iterdir()) == ["samples_6s.npz"]
    assert_clear_error(tmmoe("convert-lanes", pickled_lanes(tmp_path / "l.npy"), out, "--px-per-ft", "10",
                             "--allow-pickle"), str(out), "is a directory, not a file")


@pytest.mark.e2e
def test_stale_temporary_files_of_killed_writers_are_removed(source, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = out / ".events.4194305.abcd.tmp.csv"             # above any pid_max: a killed writer's
    alive = out / f".events.{os.getpid()}.efgh.tmp.csv"     # a running writer's: kept
    foreign = out / ".events.notes.tmp.csv"                 # not ours
    for p in (dead, alive, foreign):
        p.write_text("partial")
    r = tmmoe("data", "--source", source, "--data-dir", out, "--durations", "3")
    assert r.returncode == 0, r.stderr[-2000:]
    assert not dead.exists() and alive.exists() and foreign.exists()


# === round two: make's stamps ===============================================================
def _make(*args, **extra) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "--no-print-directory", *args], cwd=ROOT, capture_output=True, text=True,
                          env={**env(), **extra}, timeout=300)


@pytest.mark.e2e
def test_make_data_stamp_knows_its_source(valid, tmp_path):
    src = tmp_path / "city sim"                       # a space in CITYSIM_DIR
    shutil.copytree(valid, src)
    out = tmp_path / "out"
    args = ("data", f"CITYSIM_DIR={src}", f"DATA_DIR={out}", "DATA_ARGS=--durations 3 6 9")

    def ran(r):
        assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
        return "tmmoe data" in r.stdout

    assert ran(_make(*args))
    assert f"source {src}" in (out / ".source").read_text()
    assert not ran(_make(*args))                      # up to date
    (out / ".source").unlink()                        # a .done from before the record: trusted once
    assert not ran(_make(*args)) and (out / ".source").is_file()
    (out / "samples_6s.npz").unlink()
    assert ran(_make(*args)) and (out / "samples_6s.npz").is_file()   # a deleted samples file is rebuilt
    assert not ran(_make(*args))
    df = pd.read_csv(src / "rec1.csv")
    df[df.carId != 4].to_csv(src / "rec1.csv", index=False)           # the source changes
    assert ran(_make(*args))
    assert not ran(_make(*args))
    assert ran(_make(*args[:-1], "DATA_ARGS=--durations 3 6 9 --stride 4"))   # the settings change
    other = tmp_path / "other"
    shutil.copytree(valid, other)
    assert ran(_make("data", f"CITYSIM_DIR={other}", f"DATA_DIR={out}"))      # another source, same files


@pytest.mark.e2e
def test_make_citysim_outputs_default_to_their_own_directories(tmp_path):
    r = _make("-n", "data", f"CITYSIM_DIR={tmp_path / 'a b'}")
    assert f"--source '{tmp_path / 'a b'}' --data-dir 'data/citysim'" in r.stdout, r.stdout + r.stderr
    r = _make("-n", "status", f"CITYSIM_DIR={tmp_path}")
    assert "--results-dir results/citysim" in r.stdout, r.stdout + r.stderr
    r = _make("-n", "status", f"CITYSIM_DIR={tmp_path}", "PROFILE=smoke")
    assert "--results-dir results/citysim/smoke" in r.stdout, r.stdout + r.stderr
    r = _make("-n", "data")
    assert "--source 'data/surrogate' --data-dir 'data'" in r.stdout, r.stdout + r.stderr


@pytest.mark.parametrize("variable, goal, flag", [("DATA_DIR", "data", "--data-dir"),
                                                  ("RESULTS_DIR", "table1", "--results-dir"),
                                                  ("FIGURES_DIR", "figures", "--figures-dir")])
@pytest.mark.e2e
def test_make_refuses_a_directory_with_a_space(tmp_path, variable, goal, flag):
    """make cannot name targets under a path with a space: one line before anything runs, exit 2."""
    spaced = tmp_path / "my dir"
    others = {"DATA_DIR": tmp_path / "data", "RESULTS_DIR": tmp_path / "results"}
    others[variable] = spaced
    r = _make(goal, *(f"{k}={v}" for k, v in others.items()), f"{variable}={spaced}")
    assert r.returncode == 2, (r.stdout[-2000:], r.stderr[-2000:])
    assert not r.stdout.strip(), r.stdout
    (line,) = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert f"*** {variable}='{spaced}' contains a space" in line, line
    assert "give a path without spaces (a symlink to that directory will do)" in line, line
    assert f"call the tmmoe commands directly: their {flag} takes any path" in line, line
    record_message(line)
    assert not list(tmp_path.iterdir())


@pytest.mark.e2e
def test_tmmoe_data_takes_paths_with_spaces(valid, tmp_path):
    """What make refuses, the command itself accepts: source and data directory with spaces."""
    src = tmp_path / "city sim"
    shutil.copytree(valid, src)
    out = tmp_path / "my data" / "out put"
    r = tmmoe("data", "--source", src, "--data-dir", out, "--durations", "3")
    assert r.returncode == 0, r.stderr[-2000:]
    assert (out / "samples_3s.npz").is_file() and (out / "events.csv").is_file()
    assert str(src) in (out / "data_report.json").read_text()


@pytest.mark.e2e
def test_other_commands_on_a_read_only_directory(read_only, tmp_path):
    """`baselines` and `run` fail at once, when they take the run's lock in the output directory."""
    from protocol_fixtures import make_samples
    make_samples(tmp_path / "samples_3s.npz", 3, n_vehicles=10, windows=3)
    out = read_only / "runs"
    r = tmmoe("baselines", "--profile", "smoke", "--duration", "3", "--split", "random", "--fold", "0",
              "--data-dir", tmp_path, "--out", out / "b.json")
    assert_clear_error(r, str(out), "could not create the directory", "choose a writable output directory")
    r = tmmoe("run", "--profile", "smoke", "--model", "lstm", "--duration", "3", "--split", "random",
              "--fold", "0", "--data-dir", tmp_path, "--out", out / "x.json")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    (line,) = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert str(out) in line and "could not create the directory" in line and line.endswith("output directory"), line
    assert not list(tmp_path.glob("**/*.lock"))
