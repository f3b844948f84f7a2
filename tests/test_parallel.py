import math

from mmsqa.parallel import default_workers, map_processes


def test_map_processes_equals_a_plain_map():
    items = [1.0, 4.0, 9.0, 16.0, 25.0]
    assert map_processes(math.sqrt, items, workers=2) == [math.sqrt(v) for v in items]
    assert map_processes(math.sqrt, items, workers=1) == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert map_processes(math.sqrt, []) == []
    assert default_workers() >= 1


def test_stream_is_the_same_with_one_or_more_threads(small_mission):
    import numpy as np

    from mmsqa.mission import load_mission
    from mmsqa.pointstream import stream_points

    m = load_mission(small_mission)
    sensor, path = m.all_files()[0]
    a = [b.scanner for b in stream_points(m, sensor, path, 50_000, workers=1)]
    b = [b.scanner for b in stream_points(m, sensor, path, 50_000, workers=3)]
    np.testing.assert_array_equal(np.concatenate(a), np.concatenate(b))
