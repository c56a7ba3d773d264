"""The thesis' scenes and tasks: watering, drawing (section 4) and the Fig. 5 ablation.

Home configurations are IK solutions rounded to 1e-4 rad (checked in
test/test_robot_model.py). In each the TCP axes equal the base axes (tool hanging down
from a downward flange, pen pointing along +x): ``empty``: TCP at (0.45, 0, 0.45) m;
``whiteboard``: pen tip at (BOARD_X - 0.03, -0.15, 0.55) m, 3 cm in front of the start of
the maze; ``watering``: can centre at (0.40, 0, 0.35) m, spout towards +x.
The two pen scenes with a posed surface have the pen axis (TCP x) along the surface's
inward normal instead: ``whiteboard_tilted``: the pen tip 3 cm in front of the maze
start along the tilted board's normal, TCP axes = the board frame
(``sim_bridge.sim.scenes.board_pose``); ``cylinder``: the pen tip 3 cm out from the
cylinder's surface at the start of the wiping arc (5 deg above the front), TCP axes
rotated 5 deg about base y (checked in test/test_scenes_tilted.py).
"""
import math

from lfd_ros.core.robot_model import Q_NEUTRAL
from lfd_ros.tasks.registry import Generalisation, Report, Scene, Task, register_scene, \
    register_task

__all__ = []

_PLANS = 'sim_bridge.teacher.plans:'
_GEOMETRY = 'sim_bridge.sim.scenes:'

register_scene(Scene(
    'empty', tool='none', home_q=tuple(Q_NEUTRAL),
    description='the floor only'))
register_scene(Scene(
    'whiteboard', tool='pen',
    home_q=(-0.1148, -0.4943, -0.2027, -2.1283, -0.0959, 1.6423, -0.2869),
    geometry=_GEOMETRY + 'build_whiteboard', surface=_GEOMETRY + 'surface_whiteboard',
    description='a rigid board facing the robot (surface x = BOARD_X) with a maze on it'))
register_scene(Scene(
    'watering', tool='watering_can', home_q=(0.0, -0.483, 0.0, -2.4554, 0.0, 1.9724, 0.0),
    geometry=_GEOMETRY + 'build_watering',
    description='a plant in a pot on the floor in front of the robot'))


# ------------------------------------------------------------------------------ watering
_WATERING_NOTES = (
    '- The thesis missed θ_y (0.126 rad error vs 0.051 rad σ) and blamed an '
    'inaccurate can mass/inertia in its gravity compensation. Here (i) the '
    "controller's Pinocchio model carries the can exactly (the simulation's "
    'URDF), (ii) the damper acts on the velocity error and the reference '
    "acceleration is fed forward (the thesis' (24) damps the absolute velocity, "
    'which lags a moving reference by D v / K), and (iii) the joint friction '
    'is fed forward as the real arm\'s torque loop does, and (iv) setpoints are '
    'rendered at their stamps (no transport delay in the reference). What '
    'remains is what the low rotational stiffness (3-15 Nm/rad) leaves against '
    'the unmodelled 10 % of the joint friction.',
)

register_task(Task(
    'watering', scene='watering', selection=(0, 0, 0, 0, 0, 0),
    plan=_PLANS + 'WateringTask', quick_plan={'duration': 4.0, 'pause_max': 0.4},
    variants=('K_var', 'K_min', 'K_max'), controller_params='controller_watering.yaml',
    generalisation=Generalisation(start_offset=(0.05, 0.0, 0.0),
                                  start_rotation=(0.0, math.pi / 66, 0.0),
                                  goal_offset=(0.0, 0.0, 0.15),
                                  goal_rotation=(0.0, -math.pi / 16, 0.0),
                                  hold=6.0, quick_hold=4.0, target_m=0.002, target_rad=0.01),
    report=Report(
        dims=('x', 'z', 'theta_y'),
        thesis={'rms_sd': {'x': 0.033, 'z': 0.014, 'theta_y': 0.051},       # Table 1
                'variants': {'K_var': {'x': 0.012, 'z': 0.009, 'theta_y': 0.126},
                             'K_min': {'x': 0.040, 'z': 0.066, 'theta_y': 0.257},
                             'K_max': {'x': 0.012, 'z': 0.008, 'theta_y': 0.118}}},
        figures={'demonstrations': 'fig6_demonstrations.png', 'errors': 'fig8_errors.png'},
        notes=_WATERING_NOTES),
    description='carry a watering can from a start pose to the plant and pour (4.1)'))


# ------------------------------------------------------------------------------- drawing
_DRAWING_THESIS = {'rms_sd': {'y': 0.019, 'z': 0.016, 'f_x': 1.418},            # Table 2
                   'variants': {'K_var_ff': {'y': 0.009, 'z': 0.014, 'f_x': 3.646}}}


def _drawing_notes(m):
    """The drawing report's notes; the F_x error in units of σ, ours and the thesis'."""
    sd = m['rms_sd']
    ff = m['variants'].get('K_var_ff', {}).get('rms_err', {}).get('f_x')
    ratio = f'{ff / sd["f_x"]:.1f} σ' if ff is not None and sd.get('f_x') else 'n/a'
    th = _DRAWING_THESIS
    th_ratio = th['variants']['K_var_ff']['f_x'] / th['rms_sd']['f_x']
    return [
        '- `K_var_ff` is the thesis\' force control: the desired force fed '
        'forward, no force feedback (K_P = K_I = 0 in (26); the rest is our '
        'default controller, `config/controller.yaml`, whose friction feed-forward '
        'only uses the F/T reading to know when the pen is off the board). The '
        f'thesis\' F_x error: {th_ratio:.1f} σ; ours: ' + ratio + '. '
        'Open loop, the force at the pen tip is whatever the joints\' stiction '
        'leaves of J^T F_d -- a few N either way on the simulated arm -- and the '
        'pen is rigid on a stiff board, where a human-held marker has a compliant '
        'hand behind it.',
        '- `K_var_fb` is ours for contact (`config/controller_drawing.yaml` on '
        'top): PI force feedback (26) on the F/T reading, damping along the '
        'pressing axis, joint friction fed forward along the reference\'s motion '
        'only; both variants approach the board at most at 2 cm/s (guarded '
        'approach) while the pen is off it.',
        '- The recorded wrench of each 10 ms sample is the mean of the 1 kHz F/T '
        'readings in that period (`wrench_pairing: mean`): the sliding pen\'s '
        'contact force chatters at 50-500 Hz in MuJoCo, and one reading in ten '
        'would alias that into both the demonstrations\' σ and the error.',
    ]


register_task(Task(
    'drawing', scene='whiteboard', selection=(1, 0, 0, 0, 0, 0), press_sign=1.0,
    plan=_PLANS + 'DrawingTask', quick_plan={'segments': 2},
    variants=('K_var_ff', 'K_var_fb'), main_variant='K_var_fb',
    feedback_params='controller_drawing.yaml',
    report=Report(dims=('y', 'z', 'f_x'), thesis=_DRAWING_THESIS,
                  figures={'errors': 'fig12_errors.png', 'plane': 'fig11_yz.png'}, plane='yz',
                  outline=_GEOMETRY + 'maze_borders', notes=_drawing_notes),
    description='draw through the whiteboard maze pressing the pen into the board (4.1)'))


# --------------------------------------------------------------------------- orientation
register_task(Task(
    'orientation', scene='empty', experiment='lfd_ros.experiment.report:run_orientation',
    description='Fig. 5: the orientation DMP on a pi / 2 pi demonstration, each '
                'correction of 3.4.3 on and off (no robot)'))


# ----------------------------------------------------- posed and curved surfaces (issue 14)
# Contact tasks whose pressing direction is not a base axis: S is meant in the surface's
# constraint frame (a later step makes the stack use it; for now the entries carry the
# drawing task's fields and the teacher presses along the surface normal itself).
register_scene(Scene(
    'whiteboard_tilted', tool='pen',
    home_q=(-0.0566, 0.3206, -0.2189, -0.9947, -0.2962, 0.8967, -0.766),
    geometry=_GEOMETRY + 'build_whiteboard_tilted',
    surface=_GEOMETRY + 'surface_whiteboard_tilted',
    description='the whiteboard and maze tilted 30 deg about y and 20 deg about z about '
                'the maze centre (scenes.TILTED_BOARD_TILT_DEG, scenes.board_pose)'))
register_scene(Scene(
    'cylinder', tool='pen',
    home_q=(0.0028, -0.5327, -0.0028, -2.7162, -0.0016, 2.0963, 0.0013),
    geometry=_GEOMETRY + 'build_cylinder', surface=_GEOMETRY + 'surface_cylinder',
    description='a rigid horizontal cylinder (axis along y, r = 0.2 m) in front of the '
                'robot, for wiping over its front and top'))

register_task(Task(
    'drawing_tilted', scene='whiteboard_tilted', selection=(1, 0, 0, 0, 0, 0), press_sign=1.0,
    plan=_PLANS + 'TiltedDrawingTask', quick_plan={'segments': 2},
    variants=('K_var_ff', 'K_var_fb'), main_variant='K_var_fb',
    feedback_params='controller_drawing.yaml',
    report=Report(dims=('y', 'z', 'f_x'), figures={'errors': 'fig_errors.png'}),
    part_of='constraint',
    description='draw through the maze on the tilted whiteboard, pressing the pen along '
                "the board's normal; S is meant in the board (constraint) frame, x = the "
                'inward normal (scenes.board_pose)'))
register_task(Task(
    'wiping', scene='cylinder', selection=(1, 0, 0, 0, 0, 0), press_sign=1.0,
    plan=_PLANS + 'WipingTask', quick_plan={'strokes': 1},
    variants=('K_var_ff', 'K_var_fb'), main_variant='K_var_fb',
    feedback_params='controller_drawing.yaml',
    report=Report(dims=('x', 'z', 'f_x'), figures={'errors': 'fig_errors.png'}),
    part_of='constraint',
    description='wipe along an arc over the cylinder, pressing the pen along the local '
                'surface normal; S is meant in the contact (constraint) frame, x = the '
                'inward normal (scenes.cylinder_surface)'))
register_task(Task(
    'constraint', scene='whiteboard_tilted',
    experiment='lfd_ros.experiment.constraint:run_constraint',
    description='constraint frames (issue 14): drawing demonstrated upright and reproduced '
                'on the tilted board, S in the board frame and in base axes side by side; '
                'the frame identified on demonstrations on the tilted board; wiping the '
                'cylinder with S along the identified frame'))
