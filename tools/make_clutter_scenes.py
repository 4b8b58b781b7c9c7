#!/usr/bin/env python3
"""Writes scenes/clutter_pick.json and scenes/clutter_push.json: a box to grasp among four to six
other objects of different shapes, from the cameras and robot of the Pringles scene.

    tools/make_clutter_scenes.py            # writes both into scenes/

The target is a box (a cuboid's axes say how to close on it; a can's detected box turns with
nothing to hold it). Each neighbour stands in a slot around it; its shape is one of the slot's choices, its
position, yaw, colour and mass vary within ranges that keep the slots apart (no two objects start
in contact). The slots beside the target (11 cm from its axis) leave too little room for the open
hand on that side: the robot must close across the free one.
"""
import copy
import json
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent

TARGET = {"box": {"size_m": [0.055, 0.06, 0.14]}}
SMALL = [
    {"box": {"size_m": [0.06, 0.06, 0.10]}},            # a small box
    {"cylinder": {"radius_m": 0.03, "height_m": 0.16}},  # a bottle
    {"box": {"size_m": [0.05, 0.08, 0.06]}},            # a soap bar box
    {"cylinder": {"radius_m": 0.04, "height_m": 0.09}},  # a mug
]
TALL = [
    {"box": {"size_m": [0.07, 0.19, 0.27]}},            # a cereal box, its broad side to the target
    {"cylinder": {"radius_m": 0.035, "height_m": 0.22}},  # a tall bottle
    {"box": {"size_m": [0.08, 0.08, 0.12]}},            # a tea box
]
# Slots relative to the target (x away from the robot, y to its left), the shapes they may hold, and
# how far each may move and turn (degrees).
SLOTS = [
    ((0.0, 0.11), SMALL, 0.01, 180.0),     # beside the target, left
    ((0.0, -0.11), SMALL, 0.01, 180.0),    # beside the target, right (between it and the tracking camera: low ones only)
    ((0.125, 0.0), TALL, 0.01, 10.0),      # behind the target
    ((0.12, 0.20), SMALL + TALL[1:], 0.015, 180.0),
    ((-0.06, 0.22), SMALL, 0.015, 180.0),  # beside the arm's way in
    ((0.13, -0.19), SMALL + TALL[1:], 0.015, 180.0),
]
COLOURS = [[0.1, 0.35, 0.8], [0.15, 0.65, 0.2], [0.85, 0.75, 0.2], [0.6, 0.3, 0.7], [0.9, 0.5, 0.1], [0.2, 0.7, 0.7]]
CAN_XY = (0.5, 0.0)


def base_scene():
    pringles = json.loads((ROOT / "scenes" / "pringles_push.json").read_text())
    scene = {k: copy.deepcopy(pringles[k]) for k in ("cameras",)}
    scene["robots"] = copy.deepcopy(pringles["robots"])
    scene["robots"][0]["grasp"] = {"object": "box"}
    # The tracking camera higher than in the Pringles scene, looking down over the neighbours.
    tracking = scene["cameras"][0]
    tracking["look_at"] = {"eye": [0.5, -0.6, 0.6], "target": [0.5, 0.0, 0.06]}
    # The detection camera's depth as noisy as the tracking camera's.
    scene["cameras"][1]["noise"] = {"enabled": True, "depth_sigma_k_per_m": 0.0015, "rgb_sigma": 2.0}
    return scene


def objects():
    out = [{"name": "box", "shape": TARGET, "mass_kg": 0.2, "friction": 1.0, "color_rgb": [0.8, 0.1, 0.1],
            "pose": {"position": [CAN_XY[0], CAN_XY[1], 0.0], "rpy_deg": [0.0, 0.0, 0.0], "on_table": True}}]
    for i, ((dx, dy), shapes, _, _) in enumerate(SLOTS):
        out.append({"name": f"neighbour{i + 1}", "shape": shapes[0], "mass_kg": 0.3, "friction": 0.8,
                    "color_rgb": COLOURS[i],
                    "pose": {"position": [CAN_XY[0] + dx, CAN_XY[1] + dy, 0.0], "rpy_deg": [0.0, 0.0, 0.0],
                             "on_table": True}})
    return out


def random_ranges(target_jitter_m):
    r = {"/objects": {"count": [5, 7]},
         "/objects/0/pose/position": {"add_uniform": [[-target_jitter_m, -target_jitter_m, 0.0], [target_jitter_m, target_jitter_m, 0.0]]},
         "/objects/0/mass_kg": {"uniform": [0.1, 0.4]},
         "/objects/0/pose/rpy_deg": {"uniform": [[0.0, 0.0, -90.0], [0.0, 0.0, 90.0]]},
         "/cameras/0/noise/depth_sigma_k_per_m": {"uniform": [0.0005, 0.003]},
         "/cameras/1/noise/depth_sigma_k_per_m": {"uniform": [0.0005, 0.003]},
         "/light/direction_world": {"add_uniform": [[-0.4, -0.4, 0.0], [0.4, 0.4, 0.3]]}}
    for i, (_, shapes, move_m, turn_deg) in enumerate(SLOTS):
        k = i + 1
        r[f"/objects/{k}/shape"] = {"choice": shapes}
        r[f"/objects/{k}/pose/position"] = {"add_uniform": [[-move_m, -move_m, 0.0], [move_m, move_m, 0.0]]}
        r[f"/objects/{k}/pose/rpy_deg"] = {"uniform": [[0.0, 0.0, -turn_deg], [0.0, 0.0, turn_deg]]}
        r[f"/objects/{k}/mass_kg"] = {"uniform": [0.1, 0.5]}
        r[f"/objects/{k}/color_rgb"] = {"add_uniform": [[-0.1, -0.1, -0.1], [0.1, 0.1, 0.1]]}
    return r


def pick():
    scene = {"name": "clutter_pick",
             "description": "A box (5.5 x 6 x 14 cm) among four to six other objects of different shapes (boxes, bottles, a mug, a "
                            "cereal box) on the table; the ones beside it stand too close for the open hand on that "
                            "side. The robot knows the other objects only from its detection camera: it must grasp the "
                            "box without moving them (summary: collateral, knocked_over). Run it with stress --randomize.",
             "duration_s": 20.0, "seed": 1, "light": {"direction_world": [-0.3, 0.2, -1.0]}}
    scene.update(base_scene())
    scene["objects"] = objects()
    scene["perturbations"] = []
    scene["random"] = random_ranges(0.01)
    return scene


def push():
    scene = pick()
    scene["name"] = "clutter_push"
    scene["description"] = ("The clutter of clutter_pick, and a person who pushes the box away from the robot "
                            "between the neighbours beside it while the arm approaches; the robot follows it and "
                            "grasps it without moving the others. Run it with stress --randomize.")
    # The object behind the target stands farther back, to leave the push its room.
    scene["objects"][3]["pose"]["position"][0] += 0.05
    scene["perturbations"] = [{"type": "push_object", "name": "push", "at_s": 2.0, "object": "box",
                               "direction": [1.0, 0.0, 0.0], "distance_m": 0.06, "speed_mps": 0.15,
                               "height_m": -0.03, "clearance_m": 0.02}]
    r = scene["random"]
    r["/perturbations/0/at_s"] = {"uniform": [1.0, 3.5]}
    r["/perturbations/0/direction"] = {"uniform": [[1.0, -0.25, 0.0], [1.0, 0.25, 0.0]]}
    r["/perturbations/0/distance_m"] = {"uniform": [0.03, 0.06]}
    r["/perturbations/0/speed_mps"] = {"uniform": [0.08, 0.25]}
    r["/perturbations/0/height_m"] = {"uniform": [-0.04, 0.0]}
    return scene


if __name__ == "__main__":
    for scene in (pick(), push()):
        path = ROOT / "scenes" / f"{scene['name']}.json"
        path.write_text(json.dumps(scene, indent=2) + "\n")
        print(path)
