"""Survey flights: lawnmower plans at a given altitude and overlap, and the camera poses they give.

A drone flies lines along world x, alternating direction; image columns run across-track and
the top of the image looks forward, as DJI mapping missions do. The gimbal pitch is ``-90 + tilt``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from segfly.base.camera import Camera, Pose, axis_angle_to_matrix


@dataclass(frozen=True)
class Waypoint:
    line: int
    index: int  # running index along the whole flight
    time_s: float
    position: np.ndarray  # drone position (world, metres)
    heading: float  # direction of travel, radians from +x towards +y


def plan_size(area: float, altitude: float, camera: Camera, forward_overlap: float, side_overlap: float):
    """(flight lines, frames a line) of a lawnmower plan. The spacing follows the pinhole footprint at the nominal
    altitude: along-track from the image height, across-track from the image width."""
    step = (1.0 - forward_overlap) * altitude * camera.height / camera.fy
    spacing = (1.0 - side_overlap) * altitude * camera.width / camera.fx
    return int(np.ceil(area / spacing)) + 1, int(np.ceil(area / step)) + 1


def lawnmower(
    area: float,
    altitude: float,
    camera: Camera,
    forward_overlap: float,
    side_overlap: float,
    speed: float,
    ground_z: float = 0.0,
    turn_s: float = 8.0,
) -> list[Waypoint]:
    """Trigger positions covering ``[0, area]^2`` at ``altitude`` above ``ground_z`` (:func:`plan_size` of them)."""
    n_lines, n_frames = plan_size(area, altitude, camera, forward_overlap, side_overlap)
    ys = np.linspace(0.0, area, n_lines)
    xs = np.linspace(0.0, area, n_frames)
    dt = (xs[1] - xs[0]) / speed
    waypoints, t = [], 0.0
    for line, y in enumerate(ys):
        forward = line % 2 == 0
        heading = 0.0 if forward else np.pi
        for x in xs if forward else xs[::-1]:
            waypoints.append(Waypoint(line, len(waypoints), t, np.array([x, y, ground_z + altitude]), heading))
            t += dt
        t += turn_s
    return waypoints


def nadir_rotation(heading: float, tilt_deg: float = 0.0) -> np.ndarray:
    """World-to-camera rotation of a camera looking down, top of image forward, tilted forward by tilt."""
    h = np.array([np.cos(heading), np.sin(heading), 0.0])
    right = np.array([np.sin(heading), -np.cos(heading), 0.0])
    tilt = np.radians(tilt_deg)
    z = np.cos(tilt) * np.array([0.0, 0.0, -1.0]) + np.sin(tilt) * h
    y = np.cross(z, right)
    return np.stack([right, y, z])  # rows: camera axes in world coordinates


def perturb(pose: Pose, rng: np.random.Generator, position_m: float, rotation_deg: float) -> Pose:
    """The pose with Gaussian noise on the centre (metres) and the attitude (degrees, per axis)."""
    dR = axis_angle_to_matrix(rng.normal(0.0, np.radians(rotation_deg), 3))
    return Pose.from_center(dR @ pose.R, pose.center + rng.normal(0.0, position_m, 3))


def speed_vector(waypoint: Waypoint, speed: float) -> np.ndarray:
    return speed * np.array([np.cos(waypoint.heading), np.sin(waypoint.heading), 0.0])


def consumer_gnss_error(
    flight: list[Waypoint], rng: np.random.Generator, bias_m: float, drift_s: float, jitter_m: float, heading_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """Position offsets (N, 3, metres) and heading errors (N, radians) a drone without RTK records at
    the waypoints of one flight: a bias that drifts between random values every ``drift_s`` seconds
    (``bias_m`` per horizontal axis, half of it in height; linear in between) plus per-frame jitter, and
    a compass heading error that drifts the same way (``heading_deg``) plus a third of it per frame."""
    times = np.array([wp.time_s for wp in flight])
    knots = np.arange(0.0, times.max() + drift_s, drift_s)
    bias_knots = rng.normal(0.0, 1.0, (len(knots), 3)) * np.array([bias_m, bias_m, bias_m / 2])
    bias = np.stack([np.interp(times, knots, bias_knots[:, k]) for k in range(3)], axis=1)
    heading_knots = rng.normal(0.0, np.radians(heading_deg), len(knots))
    heading = np.interp(times, knots, heading_knots) + rng.normal(0.0, np.radians(heading_deg) / 3, len(times))
    return bias + rng.normal(0.0, jitter_m, (len(times), 3)), heading
