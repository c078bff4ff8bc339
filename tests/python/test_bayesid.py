"""The Python package: the same numbers as the CLI, clean rejections, threads."""
import json
import os
import sys
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

import bayesid

CLI = os.environ.get("BAYESID_CLI", "bayesid")
SOURCE = Path(os.environ.get("BAYESID_SOURCE_DIR", Path(__file__).resolve().parents[2]))
DATA = SOURCE / "examples" / "data" / "bank-d4.csv"
TRUTH = SOURCE / "examples" / "data" / "bank-d4.truth.csv"
EB = "fir(n=20, kernel=tc) | ml | eb"


def cli(*args):
    out = subprocess.run([CLI, *args], check=True, capture_output=True, text=True)
    return out.stdout


def read_csv(path):
    table = np.genfromtxt(path, delimiter=",", names=True)
    return {name: np.asarray(table[name], dtype=float) for name in table.dtype.names}


def test_fit_equals_the_cli_bit_for_bit():
    rec, truth = read_csv(DATA), read_csv(TRUTH)["g"]
    for args, kwargs in [([], {}), (["--truth", str(TRUTH)], {"truth": truth}),
                         (["--split", "0.7", "--seed", "5"], {"split": 0.7, "seed": 5})]:
        ref = json.loads(cli("fit", "--spec", EB, "--data", str(DATA), *args))
        r = bayesid.fit(EB, rec["u"], rec["y"], **kwargs)
        assert set(r) == set(ref) | set()  # the same keys
        assert isinstance(r["g"], np.ndarray) and r["g"].dtype == np.float64
        assert np.array_equal(r["g"], np.asarray(ref["g"]))
        assert np.array_equal(r["theta"], np.asarray(ref["theta"]))
        assert r["hyperparameters"] == ref["hyperparameters"]
        assert r["hyperparameter_order"] == ref["hyperparameter_order"] == ["lambda", "beta"]
        assert r["sigma2"] == ref["sigma2"] and r["evidence"] == ref["evidence"]
        assert r["spec"] == ref["spec"]
        if "truth" in kwargs:
            assert r["fit"] == ref["fit"]
        if "split" in kwargs:
            assert r["validation"]["rows"] == ref["validation"]["rows"]
            assert r["validation"]["simulation_fit"] == ref["validation"]["simulation_fit"]


def test_arrays_are_views_of_the_result():
    rec = read_csv(DATA)
    r = bayesid.fit(EB, rec["u"], rec["y"])
    assert not r["g"].flags.owndata and r["g"].base is not None
    g = r["g"]
    del r  # the array keeps the result alive
    assert np.all(np.isfinite(g)) and g.shape == (20,)


def test_strided_and_two_dimensional_inputs():
    rec = read_csv(DATA)
    both = np.stack([rec["u"], rec["y"]], axis=1)  # (N, 2) row-major: columns are strided
    a = bayesid.fit(EB, both[:, 0], both[:, 1])
    b = bayesid.fit(EB, rec["u"].reshape(-1, 1), rec["y"].reshape(-1, 1))
    c = bayesid.fit(EB, list(rec["u"]), list(rec["y"]))
    assert np.array_equal(a["g"], b["g"]) and np.array_equal(a["g"], c["g"])


def test_several_inputs_and_outputs():
    rng = np.random.default_rng(3)
    n = 300
    u = rng.standard_normal((n, 2))
    y = np.zeros((n, 2))
    y[1:, 0] = 0.5 * u[:-1, 0] + 0.2 * u[:-1, 1]
    y[1:, 1] = u[:-1, 1] - 0.3 * u[:-1, 0]
    y += 0.05 * rng.standard_normal((n, 2))
    r = bayesid.fit("fir(n=10, kernel=tc) | ml | eb", u, y)
    assert [o["output"] for o in r["outputs"]] == ["y1", "y2"]
    g = r["outputs"][0]["g"]
    assert set(g) == {"u1", "u2"} and g["u1"].shape == (10,)
    assert abs(g["u1"][0] - 0.5) < 0.05 and abs(r["outputs"][1]["g"]["u1"][0] + 0.3) < 0.05  # lag 1
    assert r["outputs"][0]["hyperparameter_order"] == ["u1.lambda", "u1.beta", "u2.lambda", "u2.beta"]


def test_bad_shapes_and_dtypes_are_rejected_cleanly():
    u = np.linspace(0, 1, 100)
    with pytest.raises(TypeError, match="float64"):
        bayesid.fit(EB, np.arange(100), u)
    with pytest.raises(ValueError, match="shape"):
        bayesid.fit(EB, np.zeros((10, 10, 2)), u)
    with pytest.raises(TypeError):
        bayesid.fit(EB, ["a", "b"], [1.0, 2.0])
    with pytest.raises(bayesid.DataError) as e:
        bayesid.fit(EB, u, u[:90])
    assert "rows" in str(e.value)
    bad = u.copy()
    bad[41] = np.nan
    with pytest.raises(bayesid.DataError) as e:
        bayesid.fit(EB, bad, u)
    assert e.value.row == 42 and e.value.column == 1 and e.value.exit_code == 3
    assert isinstance(e.value, bayesid.Error)


def test_names_and_truths_that_do_not_fit_are_refused():
    u = np.linspace(0, 1, 100)
    y = np.sin(7 * u)
    with pytest.raises(bayesid.DataError, match="2 input names for 1 input column"):
        bayesid.fit(EB, u, y, inputs=["a", "b"])
    with pytest.raises(bayesid.DataError, match="2 output names for 1 output column"):
        bayesid.fit(EB, u, y, outputs=["y1", "y2"])
    with pytest.raises(bayesid.UsageError, match="non-empty, without ','"):
        bayesid.fit(EB, u, y, inputs=["a,b"])
    with pytest.raises(bayesid.UsageError, match="non-empty"):
        bayesid.fit(EB, u, y, inputs=[""])
    assert bayesid.fit(EB, u, y, inputs=["drive"])["data"]["inputs"] == ["drive"]
    # A truth with a NaN or an Inf: a data error that names it (not "identically zero", not exit 5).
    for bad in (np.array([1.0, np.nan, 0.5]), np.array([np.inf, 1.0])):
        with pytest.raises(bayesid.DataError, match="non-finite value"):
            bayesid.fit(EB, u, y, truth=bad)


def test_spec_errors_carry_the_position():
    with pytest.raises(bayesid.SpecError) as e:
        bayesid.Pipeline("fir(n=5) | nosuchstage")
    assert e.value.position == 11 and e.value.spec == "fir(n=5) | nosuchstage"
    assert "^" in str(e.value) and e.value.exit_code == 2
    with pytest.raises(bayesid.SpecError):
        bayesid.fit("fir(n=-3) | ls", [1.0, 2.0], [1.0, 2.0])


def test_pipeline_canonical_explain_and_help():
    p = bayesid.Pipeline("fir(n=20, kernel=tc) | ml | eb")
    assert p.canonical == json.loads(cli("fit", "--spec", EB, "--data", str(DATA)))["spec"]
    assert p.explain().startswith(p.canonical)
    assert bayesid.Pipeline(p.canonical).canonical == p.canonical
    assert "spec" in bayesid.fit.__doc__ and "float64" in bayesid.Pipeline.run.__doc__
    assert repr(p).startswith("bayesid.Pipeline(")


def test_plugins_is_the_cli_listing():
    ref = json.loads(cli("plugins", "--json"))
    mine = bayesid.plugins()
    assert [(c["kind"], c["name"], c["file"]) for c in mine] == [(c["kind"], c["name"], c["file"]) for c in ref]
    assert [[p["name"] for p in c["params"]] for c in mine] == [[p["name"] for p in c["params"]] for c in ref]
    assert {c["name"] for c in bayesid.plugins("kernel")} >= {"tc", "dc", "ss"}
    with pytest.raises(bayesid.UsageError):
        bayesid.plugins("nosuchkind")
    report = bayesid.plugin_report()
    assert report["problems"] == [] and len(report["plugins"]) > 5


def test_simulate_equals_the_cli_records(tmp_path):
    records = bayesid.simulate("bank(systems=2, N=300)")
    cli("simulate", "--spec", "bank(systems=2, N=300)", "--out", str(tmp_path / "bank"))
    assert len(records) == 2
    for i, rec in enumerate(records):
        ref = read_csv(tmp_path / "bank" / f"{i + 1:03}.csv")
        assert rec["u"].shape == (300,) and rec["input_names"] == ["u"]
        assert np.array_equal(rec["u"], ref["u"]) and np.array_equal(rec["y"], ref["y"])
        truth = read_csv(tmp_path / "bank" / f"{i + 1:03}.truth.csv")["g"]
        assert np.array_equal(rec["truth"], truth)
    # a generated record fits like a file
    r = bayesid.fit(EB, records[0]["u"], records[0]["y"], truth=records[0]["truth"][:20])
    assert 0 < r["fit"] <= 100
    assert records[0]["truths"] == []
    # a time-varying bank: its regimes, as the CLI's g@K columns
    tv = bayesid.simulate("tvbank(systems=1, N=300, switch=100, order=6, truth_length=20)")
    cli("simulate", "--spec", "tvbank(systems=1, N=300, switch=100, order=6, truth_length=20)", "--out",
        str(tmp_path / "tv"))
    lines = (tmp_path / "tv" / "001.truth.csv").read_text().split()
    names = lines[0].split(",")
    columns = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    ref = {n: columns[:, j] for j, n in enumerate(names)}
    assert [t["from"] for t in tv[0]["truths"]] == [1, 101]
    assert np.array_equal(tv[0]["truths"][0]["g"], ref["g@1"])
    assert np.array_equal(tv[0]["truths"][1]["g"], ref["g@101"])
    assert np.array_equal(tv[0]["truth"], ref["g@101"])


def test_threads_give_the_sequential_results():
    records = bayesid.simulate("bank(systems=4, N=400)")
    pipeline = bayesid.Pipeline("fir(n=30, kernel=dc) | ml | eb")
    sequential = [pipeline.run(r["u"], r["y"]) for r in records]
    parallel = [None] * len(records)

    def work(i):
        parallel[i] = pipeline.run(records[i]["u"], records[i]["y"])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(records))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(sequential, parallel):
        assert np.array_equal(a["g"], b["g"]) and a["hyperparameters"] == b["hyperparameters"]


def test_online_iterates_the_updates():
    rec = bayesid.simulate("bank(systems=1, N=1200)")[0]
    spec = "fir(n=40, kernel=tc) | online(every=200)"
    run = bayesid.online(spec, rec["u"], rec["y"], chunk=150, truth=rec["truth"][:40])
    updates = list(run)
    assert len(updates) >= 5 and all("fit" in up for up in updates)
    assert run.result is not None and run.result["g"].shape == (40,)
    # pushed in one piece: the same result bit for bit (a stream is chunking-invariant)
    s = bayesid.Stream(spec, truth=rec["truth"][:40])
    s.push(rec["u"], rec["y"])
    whole = s.finish()
    assert np.array_equal(whole["g"], run.result["g"]) and s.samples == 1200


def test_rls_streams_every_output_after_tuning_on_the_first_samples():
    rng = np.random.default_rng(4)
    u = rng.standard_normal((200, 2))
    y = np.column_stack([np.sin(u[:, 0]), u[:, 0] * u[:, 1]]) + 0.05 * rng.standard_normal((200, 2))
    pipeline = bayesid.Pipeline("rff(d=8, seed=1) | ml(samples=80, starts=1) | rls", ["u1", "u2"], ["y1", "y2"])
    s = pipeline.stream()
    updates = s.push(u[:50], y[:50])  # fewer than the 80 ml tunes on: nothing yet
    assert updates == []
    for t in range(50, 200):
        updates += s.push(u[t:t + 1], y[t:t + 1])
    assert [up["samples"] for up in updates] == list(range(80, 201))
    streamed, batch = s.finish(), pipeline.run(u, y)
    for a, b in zip(streamed["outputs"], batch["outputs"]):
        assert np.allclose(a["theta"], b["theta"], rtol=1e-9, atol=0)
    # bayesid.online names several columns as fit does (u1, u2; y1, y2)
    run = bayesid.online("rff(d=8, seed=1) | ml(samples=80, starts=1) | rls", u, y, chunk=40)
    assert len(list(run)) == 1 + 3 and len(run.result["outputs"]) == 2


def test_study_runs_and_summarises(tmp_path):
    out = bayesid.study("bank(systems=2, N=200)", {"eb": EB}, tmp_path / "s", jobs=1)
    assert out["total"] == 2 and out["done"] == 2 and out["failed"] == 0
    assert (tmp_path / "s" / "runs.jsonl").exists() and out["summary"]
    # forked workers give the same runs
    two = bayesid.study("bank(systems=2, N=200)", {"eb": EB}, tmp_path / "p", jobs=2, workers="processes")
    assert two["done"] == 2

    def scores(summary):  # every metric but the timings
        return {k: v for g in summary["groups"] for k, v in g["metrics"].items() if "tim" not in k}

    assert scores(two["summary"]) == scores(out["summary"]) and "fit" in scores(out["summary"])
    with pytest.raises(bayesid.UsageError):
        bayesid.study("bank(systems=1, N=200)", {"eb": EB}, tmp_path / "q", workers="fibres")


def test_version():
    assert bayesid.__version__ == json.loads(cli("fit", "--spec", EB, "--data", str(DATA)))["bayesid"]["version"]
    assert bayesid.plugin_api_version >= 6


def test_the_daisy_example_runs(tmp_path):
    script = SOURCE / "examples" / "python" / "fit_daisy.py"
    out = subprocess.run([sys.executable, str(script), str(tmp_path / "g.png")], check=True,
                         capture_output=True, text=True).stdout
    assert "simulation fit" in out and "lambda" in out
