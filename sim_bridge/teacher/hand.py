"""The scripted teacher's hand law, where the teacher's code has always found it.

The law lives in :mod:`sim_bridge.sim.hand_law` since lfd_sim runs the hand at the physics
rate (:mod:`sim_bridge.sim.hand`); the scripted teacher only streams its intent.
"""
from sim_bridge.sim.hand_law import HandGains, PoseDifferentiator, TeacherHand

__all__ = ['HandGains', 'TeacherHand', 'PoseDifferentiator']
