import pytest

from robota_gui.config import ConfigError, load_config


def test_defaults_load():
    config = load_config()
    assert config.robot.port == "sim"
    assert config.teleop.trial_quota == 20


def test_override_and_errors(tmp_path):
    good = tmp_path / "c.toml"
    good.write_text('[robot]\nport = "socket://localhost:7000"\ncommand_timeout_s = 1\n')
    config = load_config(good)
    assert config.robot.port == "socket://localhost:7000"
    assert config.robot.command_timeout_s == 1.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nbaudrate = 'fast'\n")
    with pytest.raises(ConfigError, match="baudrate must be a int"):
        load_config(bad)
    with pytest.raises(ConfigError, match="unknown setting"):
        bad.write_text("[robot]\nspeed = 3\n")
        load_config(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")
