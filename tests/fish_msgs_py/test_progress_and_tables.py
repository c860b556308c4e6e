"""The offline tools' progress bar (tqdm) and CSV writer (fish_msgs_py.progress, .tables)."""

import csv
import io
import time

from fish_msgs_py.progress import Progress
from fish_msgs_py.tables import cell, write_csv


def test_a_disabled_bar_and_a_short_run_write_nothing():
    out = io.StringIO()
    bar = Progress(5.0, 'simulate', stream=out, enabled=False)
    bar.update(2.0)
    bar.update(5.0)
    quick = Progress(5.0, 'simulate', stream=out)
    quick.update(5.0)
    assert out.getvalue() == ''


def test_a_bar_off_a_terminal_ends_with_one_full_line():
    out = io.StringIO()
    bar = Progress(4, 'tracking', stream=out, unit=' frames')
    time.sleep(1.1)  # past the delay before a bar shows
    for done in range(1, 5):
        bar(done, 4)
    bar(4, 4)  # a call after the end changes nothing
    text = out.getvalue()
    assert text.endswith('\n') and text.count('\n') == 1
    assert 'tracking' in text and '100%' in text and '4/4' in text


def test_cells_and_a_csv_that_reads_back(tmp_path):
    assert cell(None) == '' and cell(0.1 + 0.2) == '0.3' and cell(3) == '3'
    assert cell(0.1 + 0.2, float_format=None) == str(0.1 + 0.2)
    path = write_csv(tmp_path / 'a.csv', ['name', 'value'], [['a,b', cell(1.5)], ['c', '']])
    assert path.read_text() == 'name,value\n"a,b",1.5\nc,\n'
    with open(path, newline='') as f:
        assert list(csv.reader(f)) == [['name', 'value'], ['a,b', '1.5'], ['c', '']]
