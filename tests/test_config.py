"""The rig config schema: the default rig validates; every kind of mistake is refused with the key."""

from __future__ import annotations

import pytest

from foundation.config import default_sim_rig, default_sim_rig_path, load_rig, load_rig_text
from foundation.errors import ConfigError

DEFAULT_TEXT = default_sim_rig_path().read_text(encoding="utf-8")


def test_default_sim_rig_holds_the_design_facts():
    rig = default_sim_rig()
    assert rig.is_simulated
    assert rig.burners.open_count == 3
    assert rig.burners.tube_diameter_mm == 18.0 and rig.burners.bluff_body_diameter_mm == 13.0
    assert [s.azimuth_deg for s in rig.sensors] == [0.0, 120.0, 240.0]
    assert rig.speakers.azimuths_deg == [45.0, 135.0, 225.0, 315.0]
    assert set(rig.mfc_units("air")) == {"air1", "air2"} and set(rig.mfc_units("fuel")) == {"fuel"}
    assert rig.mfc["fuel"].gas == "C2H4"
    assert rig.daq.sample_rate_hz == 51200.0


def test_empty_file_is_refused():
    for text in ("", "# nothing\n"):
        with pytest.raises(ConfigError, match="empty.toml: the rig file is empty"):
            load_rig_text(text, "empty.toml")


def _error(text: str) -> str:
    with pytest.raises(ConfigError) as info:
        load_rig_text(text, "bad.toml")
    return str(info.value)


def test_typo_in_a_key_names_the_key_and_the_allowed_ones():
    message = _error(DEFAULT_TEXT.replace("tube_diameter_mm = 18.0", "tube_diamter_mm = 18.0"))
    assert message.startswith("bad.toml: unknown key 'burners.tube_diamter_mm'")
    assert "tube_diameter_mm" in message.split("allowed:")[1]
    assert len(message.splitlines()) == 1


def test_negative_diameter_names_key_value_and_rule():
    message = _error(DEFAULT_TEXT.replace("tube_diameter_mm = 18.0", "tube_diameter_mm = -18.0"))
    assert message == "bad.toml: burners.tube_diameter_mm = -18.0: Input should be greater than 0"


def test_unknown_gas_lists_the_known_ones():
    message = _error(DEFAULT_TEXT.replace('gas = "C2H4"', 'gas = "C2H5"'))
    assert "mfc.fuel.gas = 'C2H5'" in message and "unknown gas" in message and "C2H4" in message


def test_gas_names_are_case_insensitive_and_canonicalised():
    rig = load_rig_text(DEFAULT_TEXT.replace('gas = "C2H4"', 'gas = "c2h4"'), "x.toml")
    assert rig.mfc["fuel"].gas == "C2H4"


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("open_count = 3", "open_count = 2"), "azimuths_deg has 3 entries; open_count = 2"),
        (("phi_min = 0.5", "phi_min = 1.5"), "phi_min = 1.5 must be below phi_max"),
        (
            ("sample_rate_hz = 51200.0", "sample_rate_hz = 100.0"),
            "bad.toml: daq: sample_rate_hz = 100.0 is outside 1651.6..51200",
        ),
        (('unit_id = "C"', 'unit_id = "c"'), "mfc.fuel.unit_id = 'c'"),
        (("heartbeat_period_s = 0.1", "heartbeat_period_s = 1.5"), "must be shorter than watchdog"),
        (('name = "P3"', 'name = "P2"'), "sensor names repeat"),
        (("channels = [1, 2, 3, 4]", "channels = [1, 2, 3, 5]"), "each must be a distinct fgen channel 1..4"),
    ],
)
def test_inconsistent_values_are_refused_with_a_reason(change, expected):
    old, new = change
    assert old in DEFAULT_TEXT
    assert expected in _error(DEFAULT_TEXT.replace(old, new, 1))


def test_fuel_unit_with_the_wrong_gas_is_refused():
    text = DEFAULT_TEXT.replace('gas = "C2H4"\nfirmware', 'gas = "CH4"\nfirmware')
    assert "mfc.fuel: role 'fuel' needs gas 'C2H4', got 'CH4'" in _error(text)


def test_missing_required_key_is_named():
    assert "mfc.x.full_scale_slpm: required key is missing" in _error(
        '[mfc.x]\nrole = "air"\nport = "/dev/ttyUSB0"\ngas = "Air"\n'
    )


def test_toml_syntax_error_and_missing_file(tmp_path):
    assert _error("name = ").startswith("bad.toml: not valid TOML")
    with pytest.raises(ConfigError, match="cannot read rig config"):
        load_rig(tmp_path / "nope.toml")


def test_round_trip_through_a_file(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(DEFAULT_TEXT, encoding="utf-8")
    assert load_rig(path) == default_sim_rig()


def test_rig_config_reference_page_is_current():
    from pathlib import Path

    from foundation.config.reference import markdown_reference

    page = Path(__file__).resolve().parents[1] / "docs" / "rig-config.md"
    assert page.read_text(encoding="utf-8") == markdown_reference(), (
        "run: ctc rig reference > docs/rig-config.md"
    )


def _table(name: str) -> tuple[int, int]:
    """Start and end of the ``[name]`` table in the default rig text."""
    start = DEFAULT_TEXT.index(f"[{name}]\n")
    end = DEFAULT_TEXT.find("\n[", start + 1)
    return start, end


def _without_table(name: str) -> str:
    start, end = _table(name)
    return DEFAULT_TEXT[:start] + DEFAULT_TEXT[end + 1 :]


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        # the dangerous rigs `ctc rig check` accepted
        (
            ('unit_id = "B"', 'unit_id = "A"'),
            "mfc.air1, mfc.air2: the same unit_id 'A' on the bus 'sim://alicat'",
        ),
        (
            ("purge_air_slpm = 100.0", "purge_air_slpm = 10000.0"),
            "safety.purge_air_slpm = 10000: above its ceiling 600",
        ),
        (
            ("watchdog_timeout_s = 1.5", "watchdog_timeout_s = 1e9"),
            "solenoid.watchdog_timeout_s = 1e+09: above its ceiling 5 (HAZOP",
        ),
        (
            ("hot_run_max_s = 120.0", "hot_run_max_s = inf"),
            "safety.hot_run_max_s = inf: Input should be a finite number",
        ),
        (
            ("ignition_timeout_s = 5.0", "ignition_timeout_s = 1e6"),
            "safety.ignition_timeout_s = 1e+06: above its ceiling 5 (HAZOP",
        ),
        (
            ("flow_tolerance_fraction = 0.05", "flow_tolerance_fraction = 5"),
            "safety.flow_tolerance_fraction = 5: above its ceiling 0.2",
        ),
        (
            ("max_amplitude_vpp = 2.0", "max_amplitude_vpp = 50.0"),
            "fgen.limits.max_amplitude_vpp = 50: above its ceiling 2 (device rating",
        ),
        (
            ('exposure_channel = "ai3"', 'exposure_channel = "ai1"'),
            "daq.exposure_channel = 'ai1': already wired to sensors.P2.channel",
        ),
        (
            ("max_pressure_amplitude_pa = 1000.0", "max_pressure_amplitude_pa = 2000.0"),
            "above its ceiling 1166.67 (device rating",
        ),
        (("phi_max = 1.3", "phi_max = nan"), "safety.phi_max = nan: Input should be a finite number"),
        (
            ("watchdog_timeout_s = 1.5", "watchdog_timeout_s = 1.35"),
            "solenoid.heartbeat_period_s = 0.1: above its ceiling 0.05 (watchdog_timeout_s less 1.3 s (real time, also on a simulated rig)",
        ),
        (
            ("max_failed_polls = 3", "max_failed_polls = 30"),
            "max_failed_polls = 30 must not exceed comm_window_polls = 10",
        ),
    ],
)
def test_dangerous_rigs_are_refused_with_the_ceiling_and_its_reason(change, expected):
    old, new = change
    assert old in DEFAULT_TEXT
    assert expected in _error(DEFAULT_TEXT.replace(old, new, 1))


def test_no_fuel_mfc_and_no_safety_table_are_refused():
    start, end = _table("mfc.fuel")
    no_fuel = DEFAULT_TEXT[:start] + DEFAULT_TEXT[end + 1 :]
    assert "bad.toml: mfc: no unit with role = 'fuel'" in _error(no_fuel)
    assert "bad.toml: required table [safety] is missing" in _error(_without_table("safety"))
    partial = DEFAULT_TEXT.replace("purge_air_slpm = 100.0\n", "")
    assert "bad.toml: safety.purge_air_slpm: required key is missing" in _error(partial)


def test_the_same_address_on_different_buses_is_fine_and_a_spelling_does_not_hide_a_clash():
    two_buses = DEFAULT_TEXT.replace(
        'port = "sim://alicat"\nunit_id = "B"', 'port = "sim://other"\nunit_id = "A"'
    )
    assert load_rig_text(two_buses).mfc["air2"].unit_id == "A"
    spelled = DEFAULT_TEXT.replace(
        'port = "sim://alicat"\nunit_id = "B"', 'port = "/dev/./ttyUSB0"\nunit_id = "A"'
    ).replace('"sim://alicat"', '"/dev/ttyUSB0"')
    assert "the same unit_id 'A' on the bus '/dev/ttyUSB0'" in _error(spelled)
