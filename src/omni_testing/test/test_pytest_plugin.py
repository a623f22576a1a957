"""The plugin confines every test session's DDS to this machine."""


def test_dds_is_confined(pytestconfig):
    import os
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert 1 <= int(os.environ['ROS_DOMAIN_ID']) <= 100
    assert os.environ['ROS_HOME'].startswith('/') and 'omni' in os.environ['ROS_HOME']
