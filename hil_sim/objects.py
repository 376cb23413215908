"""The 14 objects of the paper's grasp experiment, as the simulated hand feels them.

Masses: YCB (Calli et al. 2015, as tabulated in dm_robotics; docs/references.md [ycb]).
Sizes: figures gathered from public descriptions (chips can 75 x 250, coffee can
102 x 139, tomato soup can 66 x 101, mustard bottle 50 x 85 x 175, sugar box 38 x 89 x 175,
mug 80 x 82, tennis ball 64.7, orange 73, foam brick 50 x 75 x 50 mm), unverified: YCB's own table
(Calli et al. 2015, Table 1) was not reachable from this workplace to check them, so they
stand as leads. The others are estimates of the YCB objects (gelatin box 28 x 85 x 73 mm,
banana about 190 mm long and 36 mm thick, pear about 60 mm wide and 100 mm tall, stacking
cup "f" about 70 mm wide and 60 mm tall); replace them with measured ones where you have
the objects.
The tangor is not in YCB: modelled, as the issue asks, as a citrus a little larger and
flatter than the orange (80 mm wide, 68 mm tall, 60 g like a plastic replica).

Stiffness (N/mm, at the contact): rigid cans, boxes and the mug 200 (the hand's own
compliance then dominates); a tennis ball 12 (ITF forward deformation 5.6-7.4 mm at 80 N);
the foam brick 0.6 (soft polyurethane foam, 25 % strain under about 10 N over a fingertip);
plastic fruit replicas and the banana 40 (thin hollow shells); the stacking cup 25 (thin
plastic wall). Friction against the silicone fingertip 0.6-0.9 (rubber on plastic/metal).

Thermal contact factor: how much an object at room temperature cools a skin cell that rests
on it, relative to a metal can (effusivity ratios, docs/references.md [incropera]): metal 1,
plastic and fruit replicas 0.3, foam 0.08.

Each pose gives, per finger, the width the finger closes on (mm; None: the finger misses
the object), whether the palm touches the object, and the direction of gravity in the
fingertip frame (lateral grasps: along the finger's shear axis y; top grasp: along the
fingertip's normal-tangent plane, x). Widths follow from the sizes: a lateral grasp closes
on the object's depth seen from the side, a top grasp on its width seen from above; long
objects (chips can, banana, mustard bottle, sugar box) stick out past the little finger in
some poses.
"""

from dataclasses import dataclass

from neurohand.dataset.labels import OBJECTS, POSES

FINGERS = ("thumb", "index", "middle", "ring", "little")


@dataclass(frozen=True)
class GraspObject:
    name: str
    mass_g: float
    size_mm: tuple  # (width, depth, height) as it stands on the table
    stiffness_n_per_mm: float
    friction: float
    thermal_contact: float
    shape: str  # cylinder, sphere, box, irregular


OBJECT_TABLE = {
    o.name: o
    for o in (
        GraspObject("chips_can", 205, (75, 75, 250), 200, 0.7, 1.0, "cylinder"),
        GraspObject("coffee_can", 414, (102, 102, 139), 200, 0.7, 1.0, "cylinder"),
        GraspObject("tomato_soup_can", 349, (66, 66, 101), 200, 0.7, 1.0, "cylinder"),
        GraspObject("stacking_cup", 26, (70, 70, 60), 25, 0.8, 0.3, "cylinder"),
        GraspObject("tennis_ball", 58, (64.7, 64.7, 64.7), 12, 0.9, 0.08, "sphere"),
        GraspObject("orange", 47, (73, 73, 73), 40, 0.8, 0.3, "sphere"),
        GraspObject("tangor", 60, (80, 80, 68), 40, 0.8, 0.3, "sphere"),
        GraspObject("foam_brick", 28, (50, 75, 50), 0.6, 0.9, 0.08, "box"),
        GraspObject("mustard_bottle", 603, (50, 85, 175), 60, 0.7, 0.3, "irregular"),
        GraspObject("sugar_box", 514, (38, 89, 175), 80, 0.6, 0.3, "box"),
        GraspObject("gelatin_box", 97, (28, 85, 73), 80, 0.6, 0.3, "box"),
        GraspObject("banana", 66, (36, 190, 36), 40, 0.8, 0.3, "irregular"),
        GraspObject("mug", 118, (80, 80, 82), 200, 0.7, 0.5, "irregular"),
        GraspObject("pear", 49, (60, 60, 100), 40, 0.8, 0.3, "irregular"),
    )
}
assert tuple(OBJECT_TABLE) == OBJECTS


@dataclass(frozen=True)
class PoseGeometry:
    widths_mm: tuple  # per finger: the width it closes on, None where it misses
    palm_contact: float  # 0..1: share of the palm's cells the object presses
    gravity_axis: int  # 0 (x) or 1 (y): the fingertip shear axis gravity pulls along


def pose_geometry(obj, pose):
    """How a grasp of `obj` in `pose` meets the hand (see the module docstring)."""
    width, depth, height = obj.size_mm
    if pose == "top":
        span, across = min(width, depth), max(width, depth)
        gravity_axis = 0
    else:
        # lateral: the hand closes around the object's horizontal section; turned by 90
        # degrees, the other horizontal side faces the palm
        across = height
        span = depth if pose == "lateral_front" else width
        gravity_axis = 1
    widths = []
    reach_mm = 95.0  # a finger's span across the palm, QB SoftHand size
    for k, finger in enumerate(FINGERS):
        offset = abs(k - 2) * 22.0  # fingers 22 mm apart; the middle finger on the centre
        if finger == "thumb":
            widths.append(span)  # the thumb opposes the fingers on the object's centre
        elif offset < across / 2 + 10 and span < reach_mm + 20:
            # the finger lands on the object; on a round object off-centre fingers meet
            # a narrower chord
            chord = span
            if obj.shape in ("sphere", "cylinder") and pose == "top":
                half = span / 2
                chord = 2 * max(half**2 - offset**2, (0.3 * half) ** 2) ** 0.5
            widths.append(chord)
        else:
            widths.append(None)
    palm = min(1.0, across / 120.0) if span > 45 else 0.0  # small objects stay in the fingers
    return PoseGeometry(tuple(widths), palm, gravity_axis)


assert POSES == ("lateral_front", "lateral_rotated", "top")
