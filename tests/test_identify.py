"""EA identification from pretension steps, on a simulated device whose EA the tool is not told."""

import json
from dataclasses import replace

import pytest

from cablehaptics.calibration.stiffness_identification import identify_cable_stiffness
from cablehaptics.cli.main import main
from cablehaptics.device import load_device, paper_device
from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments.transparency import scaled_ea_spec
from cablehaptics.simulation import SimulatedDevice


@pytest.mark.parametrize("factor, plant", [(1.3, "lumped"), (0.75, "rigid")])
def test_identified_ea_is_the_simulated_one(factor, plant):
    nominal = paper_device()
    true = scaled_ea_spec(nominal, factor)
    device = SimulatedDevice(true, plant=plant, seed=3)
    # the tool gets the nominal spec (EA = 20 kN), only the encoder pose from the device
    spec = replace(nominal, initial_lengths=device.spec.initial_lengths)
    r = identify_cable_stiffness(device, spec, steps=4)
    ea = true.cable_stiffness_ea
    assert abs(r.ea - ea) < 0.1 * ea  # the acceptance
    assert abs(r.ea - ea) < 4.0 * r.uncertainty  # and the stated uncertainty holds it
    assert 0.0 < r.relative_uncertainty < 0.02
    assert len(r.estimates) == 4 and r.null_space_stretch > 100 * spec.reel.length_per_count


def test_identify_command_writes_the_identified_device(tmp_path, capsys):
    out = tmp_path / "id.json"
    dev = tmp_path / "identified.toml"
    assert main(["identify", "--simulated-ea-factor", "1.25", "--steps", "2", "--out", str(out),
                 "--write-device", str(dev)]) == 0
    assert "EA = " in capsys.readouterr().out
    ea = json.loads(out.read_text())["ea_n"]
    assert ea == pytest.approx(25000.0, rel=0.02)
    assert load_device(dev).cable_stiffness_ea == pytest.approx(ea, rel=1e-9)


def test_identify_rejects_bad_input_and_writes_nothing(tmp_path, capsys):
    dev = tmp_path / "identified.toml"
    assert main(["identify", "--low", "70", "--high", "20", "--write-device", str(dev)]) == 2
    err = capsys.readouterr().err
    assert "high" in err and len(err.strip().splitlines()) == 1
    assert not dev.exists()
    with pytest.raises(ConfigurationError):
        identify_cable_stiffness(None, paper_device(), steps=1)
