"""Sidebar cards: play controls, what the arena shows, and the scenario the next Reset builds."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import solara

from swarm_forage.agents.policies import REGISTRY
from swarm_forage.model.scenario import PARAMETERS
from swarm_forage.visualization.overlays import OVERLAYS, ROBOT_OVERLAYS, offered
from swarm_forage.visualization.scene import View
from swarm_forage.visualization.session import AppModel, map_names, problem, world_names

WORLD_LAYOUT = "(the world's layout)"
#: the choices of "steps per frame": 1 to 1,000 rounds between two pictures, in the 1-2-5 series
STEPS_PER_FRAME = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000)
#: the parameters set with a slider; each slider's ends, label and value come from the
#: parameter's declaration (``Param``): see ``slider_range``
SLIDERS = ("robots", "pucks", "alpha", "gamma")
#: a slider's top for a parameter declared without an upper bound: what fits the app's arena
#: and pace, not a limit of the model (larger counts work from code and the command line)
SLIDER_MAX = {"robots": 10, "pucks": 30}
#: the float sliders' step; an open bound (alpha > 0, gamma < 1) stays one step inside
SLIDER_STEP = 0.01


@solara.component
def PlayCard(
    model: solara.Reactive[AppModel],
    settings: solara.Reactive[dict[str, Any]],
    playing: solara.Reactive[bool],
    per_frame: solara.Reactive[int],
    show: Callable[[], object],
) -> None:
    """Reset, play/pause, step, skip to the end of the run; and how many steps play advances
    between two frames. ``show`` puts the model's frame on the page."""
    current = model.value
    running = current.running
    skipping = solara.use_reactive(False)

    def reset() -> None:
        playing.set(False)
        old = model.value
        model.set(AppModel(settings.value))
        old.stop()

    def step() -> None:
        current.advance(per_frame.value)
        show()

    def skip(cancel: threading.Event) -> None:  # a run may take seconds: not in the page's thread
        if skipping.value:
            current.finish_run()
            show()
            skipping.set(False)

    solara.use_thread(skip, dependencies=[skipping.value], intrusive_cancel=False)

    with solara.Card("Controls"):
        with solara.Row(justify="space-between"):
            solara.Button("Reset", color="primary", on_click=reset)
            solara.Button(
                "❚❚" if playing.value else "▶",
                color="primary",
                on_click=lambda: playing.set(not playing.value),
                disabled=not running,
            )
            solara.Button(
                "Step", color="primary", on_click=step, disabled=playing.value or not running
            )
        solara.Select(
            "steps per frame",
            values=list(STEPS_PER_FRAME),
            value=per_frame.value,
            on_value=per_frame.set,
        )
        solara.Button(
            "Skip to end of run",
            on_click=lambda: skipping.set(True),
            disabled=not running or skipping.value,
            color="primary",
            outlined=True,
            block=True,
        )


@solara.component
def ViewCard(model: solara.Reactive[AppModel], view: solara.Reactive[View]) -> None:
    """The overlay shown on the arena, and the robot it is about (the policy decides which)."""
    current = model.value
    choices = offered(current.policy)
    shown = view.value.overlay if view.value.overlay in choices else "none"

    def show(**change: Any) -> None:
        view.set(replace(view.value, **change))

    with solara.Card("View"):
        solara.Select(
            "overlay",
            values=[OVERLAYS[k] for k in choices],
            value=OVERLAYS[shown],
            on_value=lambda text: show(overlay=_key(text)),
        )
        if shown in ROBOT_OVERLAYS:
            robots = list(range(current.scenario.robots))
            solara.Select(
                "robot",
                values=robots,
                value=min(view.value.robot, robots[-1]),
                on_value=lambda i: show(robot=i),
            )


def slider_range(name: str) -> tuple[float, float]:
    """A slider's ends: the declared bounds (one step inside an open one), or ``SLIDER_MAX``."""
    param = PARAMETERS[name]
    step = 1 if param.kind is int else SLIDER_STEP
    if param.low is None:
        raise ValueError(f"{name} is declared without a lower bound: no slider can show it")
    low = param.low + (step if param.low_open else 0)
    if param.high is not None:
        high = param.high - (step if param.high_open else 0)
    elif name in SLIDER_MAX:
        high = SLIDER_MAX[name]
    else:
        raise ValueError(f"{name} is declared without an upper bound: give it a SLIDER_MAX")
    return low, high


def _slider(name: str, value: Any, on_value: Callable[[Any], None]) -> None:
    param = PARAMETERS[name]
    low, high = slider_range(name)
    if param.kind is int:
        solara.SliderInt(
            f"{param.label}: {value}", value=value, min=low, max=high, on_value=on_value
        )
    else:
        solara.SliderFloat(
            f"{param.label}: {value:.2f}",
            value=value,
            min=low,
            max=high,
            step=SLIDER_STEP,
            on_value=on_value,
        )


def _key(label: str) -> str:
    return next(k for k, text in OVERLAYS.items() if text == label)


def _number(name: str, value: Any, on_value: Callable[[Any], None]) -> None:
    param = PARAMETERS[name]
    if param.kind is int:
        solara.InputInt(param.label, value=value, on_value=on_value)
    elif param.kind is bool:
        solara.Checkbox(label=param.label, value=value, on_value=on_value)
    elif param.choices:
        solara.Select(param.label, values=list(param.choices), value=value, on_value=on_value)
    else:
        solara.InputFloat(param.label, value=value, on_value=on_value, optional=param.optional)


@solara.component
def ScenarioCard(settings: solara.Reactive[dict[str, Any]]) -> None:
    """Policy (with its own parameters), map, swarm and learning settings, seed.

    Edits go to a draft; the settings Reset reads change only while the draft is valid, so a bad
    combination shows its message here and the model playing goes on undisturbed.
    """
    draft = solara.use_reactive(settings.value)
    values = draft.value

    def setter(name: str) -> Callable[[Any], None]:
        def set_value(value: Any) -> None:
            new = {**draft.value, name: value}
            draft.set(new)
            if problem(new) is None:
                settings.set(new)

        return set_value

    policy = values["policy"]
    with solara.Card("Scenario", subtitle="Reset builds a new model from these"):
        solara.Select("policy", values=list(REGISTRY), value=policy, on_value=setter("policy"))
        own = [p.name for p in REGISTRY[policy].PARAMS]
        for name in own:  # a policy registered since these settings were made: its defaults
            _number(name, values.get(name, PARAMETERS[name].default), setter(name))
        if not own:
            solara.Text(f"{policy} has no parameters of its own")
        solara.Select(
            "world", values=world_names(), value=values["world"], on_value=setter("world")
        )
        maps = [WORLD_LAYOUT, *map_names()]
        solara.Select(
            "map",
            values=maps,
            value=values["map"] or WORLD_LAYOUT,
            on_value=lambda m: setter("map")(None if m == WORLD_LAYOUT else m),
        )
        for name in SLIDERS:
            _slider(name, values[name], setter(name))
        for name in ("steps_per_run", "runs"):
            _number(name, values[name], setter(name))
        solara.InputText("seed", value=str(values["seed"]), on_value=setter("seed"))
        trouble = problem(values)
        if trouble:
            solara.Error(f"{trouble}; Reset keeps the last valid settings.")
