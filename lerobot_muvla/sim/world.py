"""A loaded house: geometry, navigation grid and renderer, cached per process.

Generating a house, its navigation grid and its distance fields costs tens of milliseconds; an
evaluation visits each house many times, so worlds are kept in a small LRU cache.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

from lerobot_muvla.sim.navigation import NavGrid
from lerobot_muvla.sim.scene import House

_CACHE: OrderedDict[tuple[int, str], World] = OrderedDict()
CACHE_SIZE = 16


@dataclass
class World:
    house: House
    nav: NavGrid
    _renderers: dict[tuple, object] = field(default_factory=dict)

    def renderer(self, width: int, height: int, **kwargs):
        """One renderer per image size and sensor settings, built on first use."""
        key = (width, height, tuple(sorted(kwargs.items())))
        if key not in self._renderers:
            from lerobot_muvla.sim.render import Renderer

            self._renderers[key] = Renderer(self.house, width=width, height=height, **kwargs)
        return self._renderers[key]


def load_world(house_seed: int, style: str = "default") -> World:
    key = (int(house_seed), style)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    from lerobot_muvla.sim.houses import generate_house

    house = generate_house(int(house_seed), style)
    world = World(house=house, nav=NavGrid(house))
    _CACHE[key] = world
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return world
