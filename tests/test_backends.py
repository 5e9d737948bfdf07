"""The device backend registry, open_device, the --hardware flags and the Controller protocol."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.cli.main import main
from cablehaptics.device import backends
from cablehaptics.errors import ConfigurationError, DriverNotAvailableError
from cablehaptics.runtime import Controller, load_log
from cablehaptics.simulation import SimulatedDevice


def test_import_cablehaptics_imports_no_driver_or_hardware_library():
    code = ("import sys, cablehaptics as ch; ch.open_device; "
            "bad = [m for m in ('can', 'canopen', 'cablehaptics.drivers.hardware_device', "
            "'cablehaptics.drivers.netft', 'cablehaptics.drivers.cia402') if m in sys.modules]; "
            "print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_no_section_gives_the_simulated_device_as_the_session_would():
    dev = ch.open_device(None, seed=3)
    ref = SimulatedDevice(ch.paper_device(), seed=3)
    assert isinstance(dev, SimulatedDevice)
    for _ in range(20):
        for d in (dev, ref):
            d.command_torques([0.2] * 4)
            d.advance(1e-3)
    assert dev.read_force() == ref.read_force()
    assert dev.read_cable_lengths() == ref.read_cable_lengths()


def test_simulated_backend_from_a_file_takes_its_plant(tmp_path):
    path = tmp_path / "h.toml"
    path.write_text('[hardware]\nbackend = "simulated"\nplant = "rigid"\nseed = 2\n')
    dev = ch.open_device(path)
    assert isinstance(dev, SimulatedDevice) and dev.plant_name == "rigid"
    assert ch.open_device({"hardware": {"backend": "simulated"}}).plant_name == "lumped"
    # the section's own keys given directly
    assert ch.open_device({"backend": "simulated", "plant": "rigid"}).plant_name == "rigid"


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('[hardware]\nbackend = "simulated"\nplnt = "rigid"\n', "hardware.plnt"),
        ('[hardware]\nbackend = "simulated"\nplant = "wobbly"\n', "hardware.plant"),
        ('[hardware]\nbackend = 3\n', "hardware.backend"),
        ('hardware = 3\n', "hardware"),
        ('[hardware]\nbackend = "simulated"\n[other]\nx = 1\n', "other"),
    ],
)
def test_bad_files_name_the_file_and_the_field(tmp_path, text, field):
    path = tmp_path / "h.toml"
    path.write_text(text)
    with pytest.raises(ConfigurationError) as info:
        ch.open_device(path)
    assert info.value.field == field and info.value.source == str(path)


def test_unknown_backend_lists_the_known_ones():
    with pytest.raises(DriverNotAvailableError, match=r"unknown device backend 'nope'.*"
                       r"'simulated', 'hardware'.*cablehaptics\.devices"):
        ch.open_device({"hardware": {"backend": "nope"}})


def test_missing_extra_says_the_command_that_fixes_it(tmp_path, monkeypatch):
    (tmp_path / "needs_can_backend.py").write_text("import can\n\ndef make(t, **k):\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(sys.modules, "can", None)  # import can -> ImportError(name='can')
    monkeypatch.setitem(backends.BACKENDS, "needs_can", ("needs_can_backend", "make"))
    with pytest.raises(DriverNotAvailableError) as info:
        ch.open_device({"backend": "needs_can"})
    assert "pip install 'cablehaptics[hardware]'" in str(info.value)
    assert info.value.device == "needs_can"


def test_entry_point_backends_are_found_and_loaded(tmp_path, monkeypatch):
    """A third-party package registering a backend in the 'cablehaptics.devices' group."""
    dist = tmp_path / "thirdparty_dev-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: thirdparty-dev\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[cablehaptics.devices]\nthirdparty = thirdparty_dev:ThirdParty\n")
    (tmp_path / "thirdparty_dev.py").write_text(textwrap.dedent("""
        from cablehaptics.simulation import SimulatedDevice

        class ThirdParty(SimulatedDevice):
            @classmethod
            def from_config(cls, table, *, spec, dt, **context):
                gain = table.number("gain")
                table.finish()
                dev = cls(spec, control_dt=dt)
                dev.gain = gain
                return dev
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "thirdparty" in backends.backend_names()
    dev = ch.open_device({"backend": "thirdparty", "gain": 2.5})
    assert type(dev).__name__ == "ThirdParty" and dev.gain == 2.5
    with pytest.raises(ConfigurationError, match=r"hardware\.gian"):
        ch.open_device({"backend": "thirdparty", "gain": 1.0, "gian": 2})


def test_run_with_a_simulated_hardware_file_equals_the_plain_run(tmp_path):
    hw = tmp_path / "h.toml"
    hw.write_text('[hardware]\nbackend = "simulated"\nplant = "lumped"\n')
    args = ["run", "--duration", "0.2", "--quiet", "--seed", "4"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b"), "--hardware", str(hw)]) == 0
    a, b = load_log(tmp_path / "a"), load_log(tmp_path / "b")
    assert len(a) == len(b) == 200
    np.testing.assert_array_equal(a.vector("p"), b.vector("p"))
    np.testing.assert_array_equal(a.per_cable("torque_command"), b.per_cable("torque_command"))


def test_cli_bad_hardware_file_is_one_line_and_exit_2(tmp_path, capsys):
    hw = tmp_path / "h.toml"
    hw.write_text('[hardware]\nbackend = "simulated"\nplant = 7\n')
    out = tmp_path / "run"
    assert main(["run", "--duration", "0.1", "--quiet", "--out", str(out),
                 "--hardware", str(hw)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(hw) in err and "hardware.plant" in err
    assert not out.exists()


def test_experiment_refuses_a_non_simulated_backend(tmp_path, capsys):
    hw = tmp_path / "h.toml"
    hw.write_text('[hardware]\nbackend = "hardware"\n')
    assert main(["experiment", "bounce", "--quick", "--out", str(tmp_path / "x"),
                 "--hardware", str(hw)]) == 2
    err = capsys.readouterr().err
    assert "hardware.backend" in err and "cablehaptics run --hardware" in err
    assert backends.simulated_plant(None, "rigid") == "rigid"
    sim = tmp_path / "s.toml"
    sim.write_text('[hardware]\nbackend = "simulated"\nplant = "rigid"\n')
    assert backends.simulated_plant(sim, "lumped") == "rigid"


def test_the_admittance_controller_is_a_controller():
    from cablehaptics.experiments.scenarios import build_session

    session = build_session("free", hand=None)
    assert isinstance(session.controller, Controller)
    assert not isinstance(object(), Controller)
