"""The suite's Fast DDS profile is used unless the user chose their own."""

import xml.etree.ElementTree as ET

from fish_msgs_py.dds import PROFILE, use_suite_profile


def test_the_profile_is_set_when_nothing_else_is():
    env = {}
    assert use_suite_profile(env) == str(PROFILE)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == env['FASTDDS_DEFAULT_PROFILES_FILE']


def test_a_users_profile_or_another_rmw_is_kept():
    env = {'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml'}
    assert use_suite_profile(env) is None and env == {'FASTRTPS_DEFAULT_PROFILES_FILE':
                                                       '/mine.xml'}
    env = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert use_suite_profile(env) is None and 'FASTDDS_DEFAULT_PROFILES_FILE' not in env


def test_the_profile_gives_shared_memory_room_for_a_1280_x_720_frame():
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(PROFILE).getroot()
    shm = [t for t in root.iterfind('.//p:transport_descriptor', ns)
           if t.find('p:type', ns).text == 'SHM']
    assert int(shm[0].find('p:maxMessageSize', ns).text) >= 1280 * 720 * 3
