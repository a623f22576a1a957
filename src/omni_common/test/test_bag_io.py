import hashlib

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.qos import ReliabilityPolicy
from std_msgs.msg import String
from rosbags.rosbag2 import Reader

from omni_common.bag_io import BagError, BagReader, BagWriter, qos_from_bag
from omni_common.image_codec import bgr_to_image
from omni_common.qos import SENSOR_QOS


def write_sample_bag(path, frames=5):
    rng = np.random.default_rng(1)
    with BagWriter(path) as bag:
        bag.add_topic('/omni/image_raw', 'sensor_msgs/msg/Image', SENSOR_QOS)
        bag.add_topic('/ground_truth/pose', PoseStamped)
        for i in range(frames):
            t = 1_000_000_000 + i * 100_000_000
            image = bgr_to_image(rng.integers(0, 255, (40, 30, 3), dtype=np.uint8), frame_id='cam')
            image.header.stamp.sec, image.header.stamp.nanosec = divmod(t, 10**9)
            bag.write('/omni/image_raw', t, image)
            pose = PoseStamped()
            pose.header.frame_id = 'map'
            pose.pose.position.x = float(i)
            bag.write('/ground_truth/pose', t, pose)
    return path


def test_round_trip_and_metadata_version(tmp_path):
    path = write_sample_bag(tmp_path / 'sample')
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    reader = BagReader(path)
    assert reader.topics['/omni/image_raw'].count == 5
    assert reader.topics['/omni/image_raw'].msgtype == 'sensor_msgs/msg/Image'
    qos = qos_from_bag(reader.topics['/omni/image_raw'].qos[0])
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    poses = [m for t, _, m in reader.decoded(['/ground_truth/pose'])]
    assert [p.pose.position.x for p in poses] == [0.0, 1.0, 2.0, 3.0, 4.0]
    images = [m for t, _, m in reader.decoded(['/omni/image_raw'])]
    assert images[0].width == 30 and images[0].height == 40
    # plain rosbags reads it too (what users and CI tools use)
    with Reader(path) as plain:
        assert plain.message_count == 10


def test_chunks_are_zstd_with_crcs(tmp_path):
    from mcap.reader import make_reader
    path = write_sample_bag(tmp_path / 'sample')
    with open(path / 'sample_0.mcap', 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        indexes = summary.chunk_indexes
        assert indexes and all(ix.compression == 'zstd' for ix in indexes)
        assert reader.get_header().profile == 'ros2'
        f.seek(indexes[0].chunk_start_offset + 1 + 8)
        # chunk record: start, end, uncompressed size, then uncompressed CRC (non-zero)
        body = f.read(28)
        assert int.from_bytes(body[24:28], 'little') != 0


def test_deterministic_bytes(tmp_path):
    (tmp_path / '1').mkdir()
    (tmp_path / '2').mkdir()
    a = write_sample_bag(tmp_path / '1' / 'bag')
    b = write_sample_bag(tmp_path / '2' / 'bag')

    def digest(bag):
        return hashlib.sha256((bag / (bag.name + '_0.mcap')).read_bytes()).hexdigest()
    assert digest(a) == digest(b)


def test_refuses_to_overwrite(tmp_path):
    path = write_sample_bag(tmp_path / 'sample')
    with pytest.raises(BagError, match='not overwriting'):
        BagWriter(path)
    write_sample_bag_overwrite = BagWriter(path, overwrite=True)
    write_sample_bag_overwrite.close()
    plain = tmp_path / 'plain_folder'
    plain.mkdir()
    (plain / 'keep.txt').write_text('user data')
    with pytest.raises(BagError, match='not a rosbag2 bag'):
        BagWriter(plain, overwrite=True)
    assert (plain / 'keep.txt').read_text() == 'user data'


@pytest.mark.parametrize('case', ['missing', 'not_a_bag', 'truncated', 'garbage'])
def test_bad_bags_give_one_line_errors(tmp_path, case):
    if case == 'missing':
        path = tmp_path / 'nope'
    elif case == 'not_a_bag':
        path = tmp_path / 'folder'
        path.mkdir()
    else:
        path = write_sample_bag(tmp_path / 'sample', frames=20)
        mcap_file = path / 'sample_0.mcap'
        data = mcap_file.read_bytes()
        mcap_file.write_bytes(data[:len(data) // 2] if case == 'truncated' else b'x' * len(data))
    with pytest.raises(BagError) as info:
        reader = BagReader(path)
        list(reader.messages())
    assert '\n' not in str(info.value)


def test_overwrite_removes_only_the_bag_it_replaces(tmp_path):
    """Issue 14.1: the user's other files in the bag's folder survive --overwrite."""
    path = write_sample_bag(tmp_path / 'sample')
    old_files = sorted(p.name for p in path.iterdir())
    (path / 'notes.txt').write_text('calibration done by hand on Tuesday')
    (path / 'photos').mkdir()
    with BagWriter(path, overwrite=True) as bag:
        bag.add_topic('/new', 'std_msgs/msg/String')
        bag.write('/new', 5, String(data='fresh'))
    assert (path / 'notes.txt').read_text() == 'calibration done by hand on Tuesday'
    assert (path / 'photos').is_dir()
    assert sorted(p.name for p in path.iterdir()) == sorted(old_files + ['notes.txt', 'photos'])
    with BagReader(path) as reader:
        assert list(reader.topics) == ['/new'] and reader.message_count == 1
    assert [p.name for p in tmp_path.iterdir()] == ['sample']   # no staging folder left


def test_overwrite_refuses_a_metadata_file_that_lists_outside_paths(tmp_path):
    folder = tmp_path / 'odd'
    folder.mkdir()
    (folder / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  relative_file_paths: [../precious.txt]\n')
    (tmp_path / 'precious.txt').write_text('keep')
    with pytest.raises(BagError, match='outside the bag folder'):
        BagWriter(folder, overwrite=True)
    assert (tmp_path / 'precious.txt').read_text() == 'keep'
    (folder / 'metadata.yaml').write_text('just: text\n')
    with pytest.raises(BagError, match='not a rosbag2 bag description'):
        BagWriter(folder, overwrite=True)
    assert (folder / 'metadata.yaml').is_file()
    # 100 kB of nesting: a one-line BagError, not a RecursionError (issue 14.4)
    (folder / 'metadata.yaml').write_text('rosbag2_bagfile_information: '
                                          + '[' * 50_000 + ']' * 50_000 + '\n')
    with pytest.raises(BagError, match='refusing to replace the bag'):
        BagWriter(folder, overwrite=True)
    assert (folder / 'metadata.yaml').is_file()
