"""A robot's own frames carry its prefix; without one they are the plain REP-105 names."""
from omni_common.frames import robot_frame


def test_robot_frames_carry_the_robot_s_prefix():
    assert robot_frame('', 'base_link') == 'base_link'
    assert robot_frame('agv1', 'base_link') == robot_frame('agv1/', 'base_link') == \
        'agv1/base_link'
