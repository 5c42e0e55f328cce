"""FMUs bundled with `impactobs fmu --objective kalman` (issue 9): gains.json
records objective and certified; Kalman gains that (6.40) cannot certify
(§6.5 case II, y = q1, basic observer: its LMI is infeasible) are embedded
without P and run as uncertified, the log at initialisation says so, and
on a same-model plant (shared Δt, no friction, no noise) they still drive a
wrong initial estimate to the exact state."""

import json
import zipfile

from conftest import bundle
from fmuharness import OBSERVERS, REPO, assert_converges_exactly, closed_loop, instant_reference, two_mass_force


def test_uncertified_kalman_gains_run_and_say_so(tmp_path, make_fmu):
    # 0.3 N named: y = q1 measures one of two positions, where the default
    # level is the least one (1e-4 N, docs/tuning.md), whose small gains
    # converge too slowly for the 3 s run's exactness check.
    fmus = bundle(tmp_path, REPO / "core/models/two-mass-case2.toml", ["--objective", "kalman", "--model-error", "0.3"])
    assert "UNCERTIFIED kalman gains embedded" in fmus["log"], fmus["log"]
    with zipfile.ZipFile(fmus["observer"]) as z:
        gains = json.loads(z.read("resources/gains.json"))["observers"]
    entry = gains["passivity"]
    assert entry["objective"] == "kalman" and entry["certified"] is False
    assert "P" not in entry and entry["L1"], entry

    dt = 1e-3
    plant = make_fmu(fmus["plant"], name="plant")
    obs = make_fmu(fmus["observer"], name="passivity", logging_on=True)
    plant.init({"q0[1]": 0.01, "q0[2]": 0.0, "u0[1]": 0.0, "u0[2]": 0.0, "h": dt})
    obs.init({"observer": OBSERVERS["passivity"], "dt": dt})
    assert any("gains UNCERTIFIED" in m for _, _, m in obs.log.messages), obs.log.messages
    truth, (est,) = closed_loop(plant, [obs], 3.0, dt, 1, two_mass_force)
    assert_converges_exactly(truth, est, dt, 2, instant_reference(obs, "passivity", dt, two_mass_force))


def test_uncertified_gains_that_fail_the_contact_mode_test_are_refused(make_fmu, default_fmus):
    """Gains without P run only if the contact-mode stability test
    (docs/divergence.md) passes for the FMU's current parameters: a position
    gain of 1e3 per step makes the error maps expand (ρ ≈ 1e3), so initialisation is refused, naming the test and the mode."""
    obs = make_fmu(default_fmus["observer"], logging_on=True)
    obs.slave.setupExperiment(startTime=0.0)
    p_names = [n for n in obs.vars if n.startswith("passivity.P[")]
    l11 = float(obs.vars["passivity.L1[1,1]"].start)
    obs.set({"observer": OBSERVERS["passivity"], **{n: 0.0 for n in p_names}, "passivity.L1[1,1]": 1e3})
    obs.slave.enterInitializationMode()
    assert obs.status(obs.slave.exitInitializationMode) == 3
    (msg,) = [m for s, c, m in obs.log.errors()]
    assert "contact-mode stability test" in msg and "spectral radius 999" in msg and "uncertified" in msg, msg
    # The embedded gains without their P pass and run, labelled uncertified.
    obs.log.clear()
    obs.set({"passivity.L1[1,1]": l11})
    obs.slave.exitInitializationMode()
    assert any("UNCERTIFIED" in m and "contact-mode" in m for _, _, m in obs.log.messages), obs.log.messages
    obs.slave.doStep(0.0, 1e-3)
