"""The suite's Fast DDS profiles: shared memory only where frames flow; a user's own kept."""

import os
import xml.etree.ElementTree as ET

from fish_msgs_py.dds import (
    CONTROL_LOCALHOST_PROFILE,
    CONTROL_PROFILE,
    PROFILE,
    clear_suite_choice,
    use_suite_profile,
)

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def transports(path):
    root = ET.parse(path).getroot()
    return {t.find('p:type', NS).text for t in root.iterfind('.//p:transport_descriptor', NS)}


def test_frame_carriers_get_shared_memory_and_the_rest_do_not():
    env = {}
    assert use_suite_profile(env, large_data=True) == str(PROFILE)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == env['FASTDDS_DEFAULT_PROFILES_FILE']
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    assert use_suite_profile(env) == str(CONTROL_PROFILE)
    assert transports(PROFILE) == {'SHM', 'UDPv4'}
    assert transports(CONTROL_PROFILE) == transports(CONTROL_LOCALHOST_PROFILE) == {'UDPv4'}


def test_a_localhost_run_keeps_to_127_0_0_1_without_rmw_s_own_shared_memory():
    # under LOCALHOST rmw_fastrtps adds a shared-memory transport to any profile: the
    # control participants go SUBNET with a profile that keeps to the loopback interface
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    assert use_suite_profile(env) == str(CONTROL_LOCALHOST_PROFILE)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    root = ET.parse(CONTROL_LOCALHOST_PROFILE).getroot()
    assert [a.text for a in root.iterfind('.//p:interfaceWhiteList/p:address', NS)] == [
        '127.0.0.1'
    ]
    # a child process of this one chooses again, for its own role, from the original range
    child = dict(env)
    assert use_suite_profile(child, large_data=True) == str(PROFILE)
    assert child['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert clear_suite_choice(dict(env))['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_the_large_data_switch_overrides_the_role():
    env = {'FISH_DDS_LARGE_DATA': '1', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    assert use_suite_profile(env) == str(PROFILE)
    env = {'FISH_DDS_LARGE_DATA': '0', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    assert use_suite_profile(env, large_data=True) == str(CONTROL_PROFILE)


def test_a_users_profile_or_another_rmw_is_kept():
    env = {'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml'}
    assert use_suite_profile(env) is None and env == {
        'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml'
    }
    env = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert use_suite_profile(env) is None and 'FASTDDS_DEFAULT_PROFILES_FILE' not in env


def test_this_process_chose_large_data_for_the_probes():
    # tests/conftest.py: the test process publishes and subscribes frames
    assert os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] == str(PROFILE)
    assert use_suite_profile() == str(PROFILE)  # chosen once: a second call keeps it


def test_the_profile_gives_shared_memory_room_for_a_1280_x_720_frame():
    root = ET.parse(PROFILE).getroot()
    shm = [
        t
        for t in root.iterfind('.//p:transport_descriptor', NS)
        if t.find('p:type', NS).text == 'SHM'
    ]
    assert int(shm[0].find('p:maxMessageSize', NS).text) >= 1280 * 720 * 3


def test_localhost_only_is_lifted_too_and_restored_for_a_child():
    # ROS_LOCALHOST_ONLY=1 overrides any discovery range in Jazzy's rcl: it must go as well
    env = {'ROS_LOCALHOST_ONLY': '1'}
    assert use_suite_profile(env) == str(CONTROL_LOCALHOST_PROFILE)
    assert env['ROS_LOCALHOST_ONLY'] == '0' and env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    child = clear_suite_choice(dict(env))
    assert child.get('ROS_LOCALHOST_ONLY') == '1' and 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in child


def test_a_users_own_profile_survives_the_suite_s_marker():
    env = {
        'FISH_DDS_AUTO': '1234',
        'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml',
        'FASTDDS_DEFAULT_PROFILES_FILE': str(CONTROL_PROFILE),
    }
    assert use_suite_profile(env) is None
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/mine.xml'


def test_every_suite_profile_announces_its_participant_often():
    # a joiner (fish gait) waits for a running node's next announcement: Fast DDS's 3 s
    # default made `fish gait` take 3 s one run in two (benchmarks/bench_cli.py)
    import xml.etree.ElementTree as ElementTree

    from fish_msgs_py import dds

    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    for path in (dds.PROFILE, dds.CONTROL_PROFILE, dds.CONTROL_LOCALHOST_PROFILE, dds.UDP_PROFILE):
        root = ElementTree.parse(path).getroot()
        period = root.find(
            'p:participant/p:rtps/p:builtin/p:discovery_config/p:leaseAnnouncement', ns
        )
        assert period is not None, path
        seconds = (
            int(period.findtext('p:sec', '0', ns))
            + int(period.findtext('p:nanosec', '0', ns)) * 1e-9
        )
        assert 0 < seconds <= 0.5, (path, seconds)
