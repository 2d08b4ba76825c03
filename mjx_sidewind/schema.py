"""The per-episode metrics, one row each: its name (the field of its record,
`types.EpisodeMetrics` or `types.TerrainMetrics`, and the dataset variable that holds it),
long name and units (CF style; "1" for flags and shares), its dimensions beyond the
grid's and the episode's (`ic`), the scenes that measure it (elsewhere it holds False or
NaN) and whether a cell summary gives its mean and spread over the episodes that count.

The sweep dataset's variables and their attributes (`dataset`), the terrain dataset's
dimensions, the per-cell summaries (`experiments.summarize`,
`terrain_experiment.summarize`: `mjx-sidewind run --json`, the dataset's cell_* variables)
and the units of `run`'s table read these rows; tests/test_schema.py holds them to the
records. docs/architecture.md, "Adding a metric", gives the steps. No simulator imports.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["CYCLE_DIM", "EPISODE_METRICS", "FLAT", "GROUND_TERRAINS", "JOINT_DIM",
           "MODULE_DIM", "POSTS", "POST_TERRAINS", "SAMPLE_DIM", "TERRAIN_METRICS", "XY_DIM",
           "Metric"]

# Dimensions of a per-episode metric: whole cycles after the first (2..n), the body's
# modules, its joints, the samples of an episode, the ground plane's (x, y).
CYCLE_DIM, MODULE_DIM, JOINT_DIM, SAMPLE_DIM, XY_DIM = "cycle", "module", "joint", "sample", "xy"
# Scenes: flat ground and the post row (`experiments`), terrain bands of posts and of
# uneven ground (`terrain_experiment`; terrain.POST_FAMILIES, GROUND_FAMILIES).
FLAT, POSTS, POST_TERRAINS, GROUND_TERRAINS = ("flat", "posts", "post terrains",
                                               "ground terrains")
_TERRAINS = (POST_TERRAINS, GROUND_TERRAINS)


class Metric(NamedTuple):
  """One per-episode metric (the module docstring says what each column feeds)."""

  name: str  # record field and dataset variable
  long_name: str
  units: str
  dims: tuple[str, ...] = ()  # beyond (grid..., ic); () for one value per episode
  scenes: tuple[str, ...] = (FLAT, POSTS)
  cell_mean: bool = False  # summarized per cell as mean and spread (`*_std`)


# `types.EpisodeMetrics`, in the order of the dataset's attributes (and of the summaries'
# means); the field order is the record's.
EPISODE_METRICS = (
    Metric("speed_m_per_cycle", "speed", "m/cycle", cell_mean=True),
    Metric("speed_bl_per_cycle", "speed", "body lengths/cycle", cell_mean=True),
    Metric("cost_of_transport", "mechanical cost of transport c_mt", "1", cell_mean=True),
    Metric("wavelength_m", "measured body wavelength per fitted wave", "m", cell_mean=True),
    Metric("wavelength_per_wave_m", "measured body wavelength per commanded wave", "m",
           cell_mean=True),
    Metric("crossed", "whole body crossed the row", "1", scenes=(POSTS,)),
    Metric("jammed", "jammed between posts", "1", scenes=(POSTS,)),
    Metric("success", "traversed (crossed, not jammed, stable)", "1", scenes=(POSTS,)),
    Metric("cycles_to_traverse", "cycles to traverse", "cycles", scenes=(POSTS,)),
    Metric("reorientation_deg", "reorientation", "deg", scenes=(POSTS,)),
    Metric("unstable", "simulation unstable", "1"),
    Metric("per_cycle_displacement_m", "centre-of-geometry displacement per cycle", "m",
           dims=(CYCLE_DIM,)),
    Metric("ground_contact_fraction", "share of the steady window in ground contact", "1",
           dims=(MODULE_DIM,)),
    Metric("template_contact_fraction",
           "share of the steady window the template rests on the ground", "1",
           dims=(MODULE_DIM,)),
    Metric("contact_pattern_error",
           "share of module-samples whose contact differs from the template's", "1",
           cell_mean=True),
    Metric("contact_patches", "mean number of separate ground-contact patches", "1",
           cell_mean=True),
    Metric("slip_speed_m_per_s", "mean speed of modules in ground contact", "m/s",
           cell_mean=True),
    Metric("decided_cycles", "cycles until the outcome was decided (experiments.decided_sample)",
           "cycles"),
    Metric("heading_change_deg",
           "heading over the decided sample's gait cycle minus heading before the row", "deg",
           scenes=(POSTS,)),
    Metric("posts_touched", "most distinct posts in contact at one sample", "1",
           scenes=(POSTS,)),
    Metric("slide_along_row_spacings",
           "centre-of-geometry travel along the row from first post contact", "post spacings",
           scenes=(POSTS,)),
    Metric("joint_deflection_deg",
           "mean |measured - commanded| horizontal joint angle in post contact", "deg",
           scenes=(POSTS,)),
)

# `types.TerrainMetrics`, in the record's order.
TERRAIN_METRICS = (
    Metric("progress_m_per_cycle", "centre-of-geometry progress along +y per cycle", "m",
           dims=(CYCLE_DIM,), scenes=_TERRAINS),
    Metric("mean_progress_m_per_cycle",
           "progress along +y per cycle, end of cycle 1 to the crossing (or the end)",
           "m/cycle", scenes=_TERRAINS, cell_mean=True),
    Metric("crossed", "whole body beyond the band's far edge", "1", scenes=_TERRAINS),
    Metric("jammed", "jammed on the band", "1", scenes=_TERRAINS),
    Metric("success", "crossed (not jammed, stable, no slot miss)", "1", scenes=_TERRAINS),
    Metric("cycles_to_cross", "cycles to cross", "cycles", scenes=_TERRAINS),
    Metric("heading_deviation_deg", "direction of travel from +y", "deg", scenes=_TERRAINS,
           cell_mean=True),
    Metric("cable_work_j", "absolute cable work, end of cycle 1 to the crossing (or the end)",
           "J", scenes=_TERRAINS, cell_mean=True),
    Metric("cost_of_transport", "mechanical cost of transport c_mt", "1", scenes=_TERRAINS,
           cell_mean=True),
    Metric("compliance_share", "share of samples after cycle 1 a joint is away from its command",
           "1", dims=(JOINT_DIM,), scenes=_TERRAINS),
    Metric("obstacle_contact_share", "share of samples in contact with an obstacle", "1",
           scenes=_TERRAINS, cell_mean=True),
    Metric("unstable", "simulation unstable", "1", scenes=_TERRAINS),
    Metric("left_terrain", "a marker beyond the height field's edge", "1",
           scenes=(GROUND_TERRAINS,)),
    Metric("slot_miss", "a post within contact distance was not in the contact slots", "1",
           scenes=(POST_TERRAINS,)),
    Metric("slot_clearance_m", "nearest left-out post beyond contact distance", "m",
           scenes=(POST_TERRAINS,)),
    Metric("path_xy", "centre of geometry at each sample", "m", dims=(SAMPLE_DIM, XY_DIM),
           scenes=_TERRAINS),
)
