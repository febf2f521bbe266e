"""The window <-> core channel carries data, not code: a private pipe made before the core
starts (no listening socket, no key), JSON messages checked against each call's declaration,
an error reply for every call that does not fit, and a pickle that runs nothing."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pickle
import sys
import types
import typing
from pathlib import Path

import pytest

from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.core.control_core import CoreOptions
from robota_gui.core.core_channel import STDIO, TRANSPORTS
from robota_gui.core.core_client import CoreProcess
from robota_gui.core.core_codec import WireTypeError, converter
from robota_gui.core.core_wire import CoreGone, Target, decode_error, encode_error
from robota_gui.core.remote_devices import RemoteKeyboard
from robota_gui.robot.interface import (
    LinkStats,
    RobotError,
    RobotEvent,
    RobotIdentity,
    RobotState,
    TrialResult,
)

REPLY_S = 10.0  # an answer, not a timeout: far below the 30 s a lost reply would wait


@pytest.fixture(scope="module", params=TRANSPORTS)
def core(request, tmp_path_factory):
    """A core on each transport: the socket pair (POSIX's) and stdio (Windows', and the path
    that needs no AF_UNIX and no fd passing), both run here on Linux (issue 27)."""
    root = tmp_path_factory.mktemp("channel")
    config = Config(
        robot=RobotConfig(port="sim", sim_seed=2, sim_realtime=True),
        sessions=SessionsConfig(root=str(root / "s")),
    )
    link = CoreProcess(
        CoreOptions(config=config, use_joystick=False, start_teleop=False),
        transport=request.param,
    )
    link.transport = request.param
    yield link
    link.close()


class Plant:
    """Unpickling this makes a folder: what a pickled command would do in the core."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (os.mkdir, (str(self.path),))


def test_a_pickled_payload_runs_nothing(core, tmp_path):
    potent = tmp_path / "unpickled-here"
    pickle.loads(pickle.dumps(Plant(potent)))
    assert potent.is_dir()  # the payload does run when something unpickles it

    marker = tmp_path / "ran-in-the-core"
    pid = core.pid
    core.send_bytes_raw(pickle.dumps(Plant(marker)))
    core.send_bytes_raw(pickle.dumps(("call", 1, "core", "shutdown", (), {})))  # old shape
    # The core reads its messages in order: its answer to this ping comes after it read both.
    assert core.call(Target.CORE, "ping") == "pong"
    assert not marker.exists()
    assert core.pid == pid and core.is_alive and core.n_restarts == 0


def test_wrong_argument_types_get_an_error_reply(core):
    cases = [
        (("keyboard", "set_bindings", ["garbage"], {}), r"keyboard\.set_bindings.*KeyBindings"),
        (("robot", "launch", ["fast"], {}), r"robot\.launch argument speed: expected float"),
        (("robot", "launch", [True], {}), r"expected float, got bool"),
        (("robot", "launch", [0.5, 0.7], {}), r"robot\.launch: too many"),
        (("robot", "launch", [], {"velocity": 0.5}), r"robot\.launch"),
        (
            ("teleop", "set_settings", [{"control_hz": "fast"}], {}),
            r"settings: control_hz: expected float",
        ),
        (("teleop", "set_active_input", ["mouse"], {}), r"one of \['keyboard', 'joystick'\]"),
        (("arbiter", "acquire", "Robot learns", {}), r"a list and an object"),
    ]
    for (target, method, args, kwargs), words in cases:
        future = core.call_raw(target, method, args, kwargs)
        with pytest.raises(TypeError, match=words):
            future.result(timeout=REPLY_S)
    assert core.call(Target.CORE, "ping") == "pong"


def test_the_window_checks_its_own_calls_before_sending(core):
    keyboard = RemoteKeyboard(core, timeout_ms=100)
    before = keyboard.bindings
    with pytest.raises(TypeError, match="KeyBindings"):
        keyboard.bindings = "garbage"
    assert keyboard.bindings is before
    with pytest.raises(TypeError, match="expected float"):
        core.call(Target.ROBOT, "launch", "fast")


def test_an_unknown_target_or_method_gets_an_error_reply(core):
    for target, method, words in [
        ("nope", "ping", r"no target 'nope'"),
        ("robot", "disconnect", r"does not accept robot\.disconnect"),
        ("teleop", "_commit", r"does not accept teleop\._commit"),
        ("robot", "recent_states", r"does not accept robot\.recent_states"),
        ("robot", 5, r"does not accept robot\.5"),
    ]:
        with pytest.raises(PermissionError, match=words):
            core.call_raw(target, method, [], {}).result(timeout=REPLY_S)


def test_a_malformed_message_is_dropped_and_the_core_goes_on(core):
    for data in (b"", b"{", b"[]", b'["call"]', b'["reply", 1, true, 2]', b'"text"', b"[" * 10**5):
        core.send_bytes_raw(data)
    assert core.call(Target.CORE, "ping") == "pong"
    assert core.n_restarts == 0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_the_core_has_no_listening_socket_and_no_key(core):
    pid = core.pid
    environ = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    assert not [v for v in environ if b"KEY" in v.split(b"=")[0] and b"ROBOTA" in v]
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        target = os.readlink(fd)
        if target.startswith("socket:["):
            inodes.add(target[len("socket:[") : -1])
    listening = []
    for line in Path("/proc/net/unix").read_text().splitlines()[1:]:
        cols = line.split()
        flags, inode = int(cols[3], 16), cols[6]
        if inode in inodes and flags & 0x10000:  # __SO_ACCEPTCON: a listening socket
            listening.append(line)
    if core.transport == STDIO:  # the channel is two anonymous pipes, off fds 0 and 1
        assert os.readlink(f"/proc/{pid}/fd/0") == "/dev/null"
    else:
        assert inodes  # the channel itself
    assert listening == []


# ----- the data format ----------------------------------------------------------------------------


def sample_value(annotation, salt: int):
    """A value of `annotation` that differs from any default (salted by the field's place)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is bool:
        return salt % 2 == 0
    if annotation is int:
        return 1000 + salt
    if annotation is float:
        return 0.25 + salt
    if annotation is str:
        return f"text {salt}"
    if origin is typing.Literal:
        return args[salt % len(args)]
    if origin in (typing.Union, types.UnionType):
        return sample_value(next(a for a in args if a is not type(None)), salt)
    if dataclasses.is_dataclass(annotation):
        return build(annotation, salt)
    if origin is not None and issubclass(origin, typing.Mapping | dict):
        return {"speed": 0.5 + salt, "names": ["a", "b"], "nested": {"ok": True}}
    raise AssertionError(f"no sample for {annotation}")


def build(cls, salt: int = 0):
    hints = typing.get_type_hints(cls)
    return cls(
        **{
            f.name: sample_value(hints[f.name], salt + i)
            for i, f in enumerate(dataclasses.fields(cls))
            if f.init
        }
    )


def same(a, b) -> bool:
    """Equal, with NaN equal to NaN."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if dataclasses.is_dataclass(a):
        return type(a) is type(b) and all(
            same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    return a == b


@pytest.mark.parametrize(
    "cls", [TrialResult, RobotEvent, RobotState, RobotIdentity, LinkStats], ids=lambda c: c.__name__
)
def test_every_field_of_the_robot_types_crosses_as_itself(cls):
    value = build(cls)
    conv = converter(cls)
    plain = json.loads(json.dumps(conv.encode(value)))
    assert set(plain) == {f.name for f in dataclasses.fields(cls)}  # new fields cross too
    assert same(conv.decode(plain), value)


def test_a_trial_result_with_nan_crosses_as_nan():
    result = TrialResult(7, math.nan, math.nan, math.nan, math.nan, "aborted", "none")
    conv = converter(TrialResult)
    back = conv.decode(json.loads(json.dumps(conv.encode(result))))
    assert back.trial_id == 7 and math.isnan(back.speed) and back.outcome == "aborted"
    plain = conv.encode(result)
    plain["outcome"] = "exploded"
    with pytest.raises(WireTypeError, match="outcome: expected one of"):
        conv.decode(plain)
    plain["outcome"], plain["surprise"] = "hit", 1
    with pytest.raises(WireTypeError, match="no field 'surprise'"):
        conv.decode(plain)


def test_errors_cross_as_plain_data():
    error = decode_error(
        json.loads(json.dumps(encode_error(RobotError("busy", "in use", refusal="BUSY"))))
    )
    assert type(error) is RobotError
    assert (error.code, error.message, error.refusal) == ("busy", "in use", "BUSY")
    gone = decode_error(encode_error(CoreGone("gone away")))
    assert type(gone) is CoreGone and gone.message == "gone away" and gone.code == "link_lost"

    class Strange(ValueError):
        pass

    assert type(decode_error(encode_error(Strange("odd")))) is ValueError
    assert str(decode_error(encode_error(KeyError("k")))) == "'k'"
    unreadable = decode_error({"type": "os.system", "message": 5})
    assert type(unreadable) is RuntimeError
    made_up = decode_error({"type": "SystemExit", "message": "bye"})
    assert type(made_up) is RuntimeError  # only the listed kinds are made
