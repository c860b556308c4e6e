"""The suite's CSV files, all written one way: a header row, then rows, by ``csv.writer``
(a value holding a comma or a quote is quoted, as every CSV reader expects)."""

import csv


def cell(value, float_format='.9g'):
    """A value as a CSV cell: '' for None, a float (numpy's too) with ``float_format``
    (None: ``str``), anything else with ``str``."""
    if value is None:
        return ''
    if float_format is not None and isinstance(value, float):
        return format(value, float_format)
    return str(value)


def write_csv(path, header, rows, lineterminator='\n'):
    """Write ``header`` and ``rows`` (sequences of cells) to ``path``; return the path."""
    with open(path, 'w', newline='', encoding='utf-8') as f:
        w = csv.writer(f, lineterminator=lineterminator)
        w.writerow(header)
        w.writerows(rows)
    return path
