import inspect
from dataclasses import fields

import pytest

from robota_gui.config import (
    SECTIONS,
    Config,
    ConfigError,
    RobotConfig,
    SessionsConfig,
    TeleopConfig,
    default_config_text,
    load_config,
    load_config_reporting,
)
from robota_gui.core.control_core import connection_options
from robota_gui.robot.connection import RobotConnection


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
    with pytest.raises(ConfigError, match=r"baudrate = .fast.: must be a int"):
        load_config(bad)
    with pytest.raises(ConfigError, match="unknown setting"):
        bad.write_text("[robot]\nspeed = 3\n")
        load_config(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")


@pytest.mark.parametrize(
    ("section", "line", "words"),
    [
        ("robot", "command_timeout_s = 0", "= 0.0 is out of range: allowed 0.01 to 30.0 s"),
        ("robot", "command_timeout_s = nan", "= nan: must be a finite number"),
        ("robot", "telemetry_hz = -5", "= -5 is out of range: allowed 1 to 1000 Hz"),
        ("teleop", "input_timeout_ms = 100000000", "allowed 10 to 1000 ms"),
        ("teleop", "input_timeout_ms = 1e8", "= 100000000.0: must be a int"),
        ("teleop", "control_hz = 0", "= 0 is out of range: allowed 20 to 2000 Hz"),
        ("robot", "sim_seed = -1", "allowed 0 to 4294967295"),
        ("robot", "sim_wear_per_launch = inf", "must be a finite number"),
        ("robot", 'port = "  "', "[robot] port is empty"),
        ("teleop", "trial_quota = 0", "allowed 1 to 10000 trials"),
    ],
)
def test_values_out_of_range_name_file_key_value_and_range(tmp_path, section, line, words):
    path = tmp_path / "lab.toml"
    path.write_text(f"[{section}]\n{line}\n", encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_config(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: [{section}] {line.split(' = ')[0]}")
    assert words in message


def test_a_config_that_is_not_utf8_is_a_worded_error(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('[sessions]\nroot = "Sitzungen für Müller"\n'.encode("latin-1"))
    with pytest.raises(ConfigError, match=r"latin1.toml is not UTF-8 text \(byte \d+\)"):
        load_config(path)
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    with pytest.raises(ConfigError, match="is a folder"):
        load_config(folder)


def test_unknown_settings_are_refused_or_reported(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text("[robot]\nbaudrat = 9600\ntelemetry_hz = 100\n[gui]\ntheme = 'dark'\n")
    with pytest.raises(ConfigError, match="unknown setting 'baudrat'"):
        load_config(path)
    config, notes = load_config_reporting(path)
    assert config.robot.telemetry_hz == 100  # the rest of the file still applies
    assert notes == [
        f"{path}: [robot] has an unknown setting 'baudrat' (ignored; known: baudrate, "
        "command_timeout_s, port, sim_has_hit_sensor, sim_realtime, sim_seed, "
        "sim_wear_per_launch, telemetry_hz)",
        f"{path}: unknown section [gui] (ignored)",
    ]


def test_the_shipped_defaults_are_the_dataclass_defaults():
    # The file is the one place an operator reads them; the dataclasses must agree with it.
    assert load_config() == Config()
    assert "sim_has_hit_sensor = true" in default_config_text()


def _changed(value):
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value + 0.25
    return value + "-changed"


def test_every_robot_setting_reaches_the_robot_connection():
    changed = RobotConfig(**{f.name: _changed(getattr(RobotConfig(), f.name))
                             for f in fields(RobotConfig)})  # fmt: skip
    bound = inspect.signature(RobotConnection).bind(changed.port, **connection_options(changed))
    given = dict(bound.arguments)
    given["command_timeout_s"] = given.pop("timeout_s")
    for f in fields(RobotConfig):
        assert given[f.name] == getattr(changed, f.name), f.name


def test_every_other_setting_reaches_its_user(tmp_path):
    from robota_gui.app import build_services

    config = Config(
        sessions=SessionsConfig(root=str(tmp_path / "elsewhere")),
        teleop=TeleopConfig(
            trial_quota=7,
            control_hz=333,
            input_timeout_ms=55,
            input_loss_abort_ms=2500,
            stall_allowance_ms=250,
        ),
    )
    services = build_services(config, profile_dir=tmp_path / "p", use_joystick=False,
                              start_teleop=False)  # fmt: skip
    try:
        reached = {
            ("sessions", "root"): services.store.root == tmp_path / "elsewhere",
            ("teleop", "control_hz"): services.teleop.settings.control_hz == 333,
            ("teleop", "input_timeout_ms"): services.keyboard._timeout_ms == 55,
            ("teleop", "input_loss_abort_ms"): (
                services.teleop.settings.input_loss_abort_ms == 2500
            ),
            ("teleop", "stall_allowance_ms"): services.teleop.settings.stall_allowance_ms == 250,
            # The human-session tab reads the quota from the config it is handed whole.
            ("teleop", "trial_quota"): services.config.teleop.trial_quota == 7,
        }
    finally:
        services.close()
    expected = {(name, f.name) for name, cls in SECTIONS.items() if name != "robot"
                for f in fields(cls)}  # fmt: skip
    assert set(reached) == expected  # a new setting needs its user checked here
    assert all(reached.values()), reached


def test_sim_has_hit_sensor_false_reaches_the_simulated_robot(tmp_path):
    from robota_gui.app import build_services

    config = Config(
        robot=RobotConfig(sim_has_hit_sensor=False, sim_realtime=False),
        sessions=SessionsConfig(root=str(tmp_path / "s")),
    )
    services = build_services(config, profile_dir=tmp_path / "p", use_joystick=False,
                              start_teleop=False)  # fmt: skip
    try:
        identity = services.connection.connect()
        assert identity.has_hit_sensor is False
    finally:
        services.close()
