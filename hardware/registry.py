"""The device registry: each section `type:` -> its config class and a lazily imported factory.

Each device registers from its own package (`@CameraConfig.register_subclass("realsense", ...)`).
Packages that `hardware` must not name declare themselves as `pushbot.devices` entry points
(pyproject.toml), or are listed with `add_plugins` by whoever composes them; either is imported
only when a lookup does not find a type among those registered already.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

from hardware.errors import ConfigError

T = TypeVar("T", bound=type)
#: A callable, or the import path of one ("package.module:Name.attr"), imported on first use.
Factory = str | Callable[..., Any]


@dataclass(frozen=True)
class DeviceType:
    """One device type: its section (`role`), name, config class and `factory(config, context)`."""

    role: str
    name: str
    config: type
    factory: Factory
    #: The shared world's section the device lives in (a simulated device), or None.
    world: str | None = None


@dataclass(frozen=True)
class WorldType:
    """A world a rig's simulated devices share, configured by its own top-level section."""

    section: str
    config: type
    #: Called as factory(section_config, rig_config); what it returns has `close()`.
    factory: Factory


DEVICES: dict[str, dict[str, DeviceType]] = {"camera": {}, "pusher": {}}
WORLDS: dict[str, WorldType] = {}
#: Modules that register devices when imported, not imported yet.
PLUGINS: list[str] = []


class DeviceConfig:
    """Base of a device section's config; `role` is the section ("camera" or "pusher")."""

    role: ClassVar[str]

    @classmethod
    def register_subclass(
        cls, name: str, factory: Factory, world: str | None = None
    ) -> Callable[[T], T]:
        """Class decorator: register a config class as this role's `type: name`."""

        def decorate(config: T) -> T:
            if getattr(config, "type", None) != name:
                raise TypeError(f"{config.__qualname__}.type must default to {name!r}")
            _put(DEVICES[cls.role], name, DeviceType(cls.role, name, config, factory, world))
            return config

        return decorate


def register_world(section: str, factory: Factory) -> Callable[[T], T]:
    """Class decorator: register a config class as the top-level section `section`."""

    def decorate(config: T) -> T:
        _put(WORLDS, section, WorldType(section, config, factory))
        return config

    return decorate


def _put(table: dict[str, Any], name: str, entry: DeviceType | WorldType) -> None:
    old = table.get(name)
    if old is not None and old.config.__qualname__ != entry.config.__qualname__:
        raise ValueError(f"{name!r} is registered already, by {old.config.__qualname__}")
    table[name] = entry  # the same class again (a reloaded module) replaces its entry


def add_plugins(*modules: str) -> None:
    """Name modules that register device types when imported; they load on first need."""
    PLUGINS.extend(m for m in modules if m not in PLUGINS)


#: The entry-point group of installed packages that register device types.
ENTRY_POINT_GROUP = "pushbot.devices"
_entry_points_read = False


def load_plugins() -> None:
    """Import every plugin module not imported yet: the installed `pushbot.devices` entry
    points (read once) and those named with `add_plugins`."""
    global _entry_points_read
    if not _entry_points_read:
        _entry_points_read = True
        from importlib.metadata import entry_points

        add_plugins(*(point.value for point in entry_points(group=ENTRY_POINT_GROUP)))
    while PLUGINS:
        importlib.import_module(PLUGINS.pop(0))


def device_type(role: str, name: object) -> DeviceType | None:
    """The registered `role` type `name`, or None (plugins are loaded when it is not found)."""
    if not isinstance(name, str):
        return None
    if name not in DEVICES[role]:
        load_plugins()
    return DEVICES[role].get(name)


def device_types(role: str) -> dict[str, DeviceType]:
    """Every registered type of `role`, plugins included."""
    load_plugins()
    return dict(DEVICES[role])


def world_type(section: object) -> WorldType | None:
    """The registered world of top-level section `section`, or None."""
    if not isinstance(section, str):
        return None
    if section not in WORLDS:
        load_plugins()
    return WORLDS.get(section)


def world_sections() -> tuple[str, ...]:
    """The top-level sections of every registered world, plugins included."""
    load_plugins()
    return tuple(WORLDS)


def resolve(factory: Factory) -> Callable[..., Any]:
    """The callable `factory` names, importing its module now."""
    if callable(factory):
        return factory
    module, _, attribute = factory.partition(":")
    target: Any = importlib.import_module(module)
    for part in attribute.split("."):
        target = getattr(target, part)
    return target


class DeviceContext:
    """What a factory gets besides its config: the rig's config, the shared world (made when
    a device first needs it) and the camera's pose provider."""

    def __init__(self, rig: Any) -> None:
        self.rig = rig
        self.world: Any = None
        self.pose_provider: Callable[[], Any] | None = None

    def need_world(self, section: str) -> Any:
        """The rig's shared world, made from its section on the first call."""
        if self.world is None:
            try:
                self.world = resolve(WORLDS[section].factory)(self.rig.scene, self.rig)
            except ConfigError as exc:
                raise ConfigError(f"{self.rig.source}: {exc}") from None
        return self.world

    def close(self) -> None:
        """Close the shared world, if one was made."""
        world, self.world = self.world, None
        if world is not None:
            world.close()


def create(config: Any, context: DeviceContext) -> Any:
    """A driver for a device `config` from its registered factory (no connection yet)."""
    role = type(config).role
    entry = device_type(role, config.type)
    if entry is None:
        raise TypeError(f"no {role} type {config.type!r} is registered")
    if entry.world is not None:
        context.need_world(entry.world)
    return resolve(entry.factory)(config, context)
