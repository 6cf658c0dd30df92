import pytest

from harness.experiment.disturbances import (Clock, Combined, ConstantTorque, NoDisturbance,
                                  SinusoidalTorque, Tip, TipPulse, TipSpring, make)

TIP = Tip(0.55, 0.25, 0.1, -0.2)


def test_paper_definitions():
    assert NoDisturbance().plant_inputs(Clock(5, 1e-4), TIP) == ((0, 0, 0), (0, 0))
    assert ConstantTorque().plant_inputs(Clock(0, 1e-4), TIP).tau_d == (100.0, 100.0, 100.0)
    assert TipSpring().plant_inputs(Clock(0, 1e-4), TIP).f_tip == pytest.approx((20.0, 0.0))
    full = TipSpring(horizontal_only=False).plant_inputs(Clock(0, 1e-4), TIP).f_tip
    assert full == pytest.approx((-400 * (0.55 - 0.6), -400 * (0.25 - 0.1)))


@pytest.mark.parametrize("h", [1e-4, 2e-4, 1e-3, 5e-5])
def test_pulse_windows_in_whole_steps(h):
    p = TipPulse()
    on = [k for k in range(int(round(1.5 / h))) if p.active(Clock(k, h))]
    first, width = round(0.40 / h), round(0.01 / h)
    period = round(0.5 / h)
    expect = [first + n * period + i for n in range(3) for i in range(width)
              if first + n * period + i < round(1.5 / h)]
    assert on == expect


def test_combined_and_custom():
    c = Combined((ConstantTorque(torque_nm=(1.0, 2.0, 3.0)), TipSpring()))
    load = c.plant_inputs(Clock(0, 1e-3), TIP)
    assert load.tau_d == (1.0, 2.0, 3.0) and load.f_tip == pytest.approx((20.0, 0.0))
    assert SinusoidalTorque(frequency_hz=1.0).plant_inputs(Clock(250, 1e-3), TIP).tau_d == \
        pytest.approx((1.0, 1.0, 1.0))


def test_make_from_scenario_tables():
    assert make("pulse", force_n=[50.0, 0.0]).force_n == (50.0, 0.0)
    with pytest.raises(ValueError, match="unknown disturbance 'gust'"):
        make("gust")
    with pytest.raises(ValueError, match=r"unknown parameters \['stiffnes_n_m'\]; it takes stiffness_n_m"):
        make("spring", stiffnes_n_m=3)


def test_the_source_reads_the_tip_only_for_disturbances_that_read_it():
    import math as _math
    from harness.engine.clock import Clock as _Clock
    from harness.experiment import disturbances as d
    from harness.experiment.sources import DisturbanceSource

    class Recorder:  # no reads_tip: read, as before the attribute existed
        def plant_inputs(self, clock, tip):
            self.tip = tip
            return d.NO_LOAD
    assert DisturbanceSource(Recorder()).reads == tuple(f"plant.{v}" for v in ("x", "y", "xd", "yd"))
    assert DisturbanceSource(d.TipSpring()).reads
    for kind in ("none", "torque", "pulse", "sine"):
        assert DisturbanceSource(d.make(kind)).reads == (), kind
    assert DisturbanceSource(d.Combined((d.TipPulse(), d.TipSpring()))).reads
    assert DisturbanceSource(d.Combined((d.TipPulse(), d.ConstantTorque()))).reads == ()
    r = Recorder()
    r.reads_tip = False
    DisturbanceSource(r).values(_Clock(0, 1e-4), [])
    assert all(_math.isnan(v) for v in r.tip)  # NO_TIP: never a tip that looks real
    src = DisturbanceSource(Recorder())
    src.values(_Clock(0, 1e-4), [0.6, 0.2, 0.0, 0.1])
    assert src.disturbance.tip == (0.6, 0.2, 0.0, 0.1)
