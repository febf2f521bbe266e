"""One declaration of what crosses the process boundary (`core_surface`): the window's proxies
and the core's allow-list come from it, and every public name of a proxied class is declared
remote, local or core-only. A planted mismatch of each kind is caught."""

from __future__ import annotations

import inspect
from concurrent.futures import Future
from typing import Any, ClassVar, Protocol

import pytest

from robota_gui.core import core_surface as cs
from robota_gui.core.core_server import CoreServer
from robota_gui.core.core_wire import Target
from robota_gui.core.remote_devices import FACADES, RemoteRobot, RemoteTeleop
from robota_gui.robot.serial_robot import SerialRobot


def served_by_core(surface: type):
    return lambda name: (surface.target, name) in CoreServer.HANDLERS


@pytest.mark.parametrize("surface", cs.SURFACES, ids=lambda s: s.__name__)
def test_every_surface_agrees_with_its_classes_its_facade_and_the_core(surface):
    assert surface in FACADES, f"{surface.__name__} has no facade entry"
    assert cs.surface_problems(surface, FACADES[surface], served_by_core(surface)) == []


def test_the_allow_list_is_the_declaration_and_nothing_else():
    assert set(cs.ALLOWED_CALLS) == {s.target for s in cs.SURFACES if s.target is not None}
    for target, names in cs.ALLOWED_CALLS.items():
        surface = cs.SURFACE_OF[target]
        assert names == set(cs.calls_of(surface))
        assert not names & set(cs.names_of(surface, "local"))
    # A name the core keeps to itself is not on the list, and nor is any private one.
    assert "is_estop_latched" not in cs.ALLOWED_CALLS[Target.ROBOT]
    assert "recent_states" not in cs.ALLOWED_CALLS[Target.ROBOT]
    with pytest.raises(PermissionError, match=r"does not accept robot\.recent_states"):
        cs.spec_for(Target.ROBOT, "recent_states")
    with pytest.raises(PermissionError, match=r"no target 'nope'"):
        cs.spec_for("nope", "ping")


def test_every_handler_of_the_core_answers_a_declared_call():
    for target, method in CoreServer.HANDLERS:
        assert method in cs.ALLOWED_CALLS[target], f"{target}.{method} is handled, not declared"


def test_the_proxies_are_generated_from_the_declaration():
    proxy = cs.proxy_class(cs.RobotCalls)
    assert set(n for n in vars(proxy) if not n.startswith("_")) == set(cs.ALLOWED_CALLS["robot"])
    assert issubclass(RemoteRobot, proxy)
    # The generated method has the declared signature (and so the mirrored one).
    declared = inspect.signature(cs.RobotCalls.run_trial)
    assert inspect.signature(RemoteRobot.run_trial) == declared
    assert list(declared.parameters) == list(inspect.signature(SerialRobot.run_trial).parameters)


class RecordingLink:
    """Stands in for `CoreProcess`: records what a proxy asks for and answers at once."""

    n_restarts = 0

    def __init__(self) -> None:
        self.sent: list[tuple[str, str, list, dict, str]] = []

    def clear_in_flight(self) -> None:
        pass  # RemoteRobot.run_trial forgets the last announced trial first

    def request(self, spec: cs.CallSpec, args: tuple, kwargs: dict) -> Future[Any]:
        call_args, call_kwargs = spec.encode_args(args, kwargs)
        self.sent.append((str(spec.target), spec.name, call_args, call_kwargs, spec.mode.value))
        future: Future[Any] = Future()
        future.set_result(None)
        return future

    def cast_spec(self, spec: cs.CallSpec, args: tuple, kwargs: dict) -> None:
        self.request(spec, args, kwargs)

    def wait(self, future: Future[Any], spec: cs.CallSpec, timeout_s: float) -> Any:
        self.waited = (str(spec), timeout_s)
        return future.result()


def test_a_proxy_call_names_its_target_and_method_and_waits_as_declared():
    link = RecordingLink()
    robot = RemoteRobot(link)  # type: ignore[arg-type]
    robot.run_trial(0.5, 300.0, -10.0, -20.0, timeout_s=4.0)
    assert link.sent[-1] == ("robot", "run_trial", [0.5, 300.0, -10.0, -20.0, 4.0], {}, "call")
    assert link.waited == ("robot.run_trial", 34.0)  # its own timeout plus the declared wait
    teleop = RemoteTeleop(link, settings=None, keyboard=None, joystick=None)  # type: ignore[arg-type]
    future = teleop.discard(3, "dropped ball")
    assert isinstance(future, Future)
    assert link.sent[-1] == ("teleop", "discard", [3, "dropped ball"], {}, "request")
    with pytest.raises(TypeError, match=r"robot\.launch"):
        robot.launch(0.5, 0.7)  # one argument too many: refused before it is sent
    assert len(link.sent) == 2


# ----- planted mismatches ------------------------------------------------------------------------


class PlantedRobot(SerialRobot):
    def new_command(self, how_hard: float) -> float:
        """A method added to the driver but not to the declaration."""
        return how_hard


class PlantedRobotCalls(cs.RobotCalls, Protocol):
    """The robot's surface, mirroring a driver that grew a method."""

    mirrors: ClassVar[tuple[type, ...]] = (PlantedRobot,)


def test_a_method_of_a_proxied_class_that_is_not_declared_fails():
    problems = cs.surface_problems(PlantedRobotCalls, RemoteRobot, served_by_core(cs.RobotCalls))
    name = PlantedRobot.new_command.__name__
    assert problems == [
        f"PlantedRobot.{name} is neither exported nor declared local in PlantedRobotCalls"
    ]


class DriftedCalls(Protocol):
    target: ClassVar[Target | None] = Target.ROBOT
    lane: ClassVar[cs.Lane] = cs.Lane.POOL
    mirrors: ClassVar[tuple[type, ...]] = ()

    @cs.remote()
    def launch(self, velocity: float) -> float:
        return velocity  # never run: the declared parameter's name is what counts

    @cs.remote()
    def frobnicate(self) -> None: ...

    @cs.local("from the pushed state")
    def identity(self) -> Any: ...


class DriftedMirror:
    def launch(self, speed: float) -> float:
        return speed

    @property
    def identity(self) -> Any:
        return None


class DriftedFacade(cs.proxy_class(DriftedCalls)):  # type: ignore[misc]  # no identity
    @property
    def extra_thing(self) -> int:
        return 1


def test_a_declaration_that_drifts_from_its_class_its_facade_or_the_core_fails():
    class Drifted(DriftedCalls, Protocol):
        mirrors: ClassVar[tuple[type, ...]] = (DriftedMirror,)

    problems = cs.surface_problems(Drifted, DriftedFacade, lambda name: False)
    exported_only = DriftedCalls.frobnicate.__name__
    assert f"robot.{exported_only} is exported but the core has nothing that answers it" in problems
    assert any(
        p.startswith("robot.launch takes (velocity) but DriftedMirror.launch takes (speed)")
        for p in problems
    )
    assert "DriftedFacade lacks identity (declared in Drifted)" in problems
    assert DriftedFacade().extra_thing == 1  # a member the declaration lacks
    assert "DriftedFacade.extra_thing is not declared in Drifted" in problems
    assert len(problems) == 4, problems
