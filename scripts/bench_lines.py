"""Reading the bench executables' output: one JSON object per line."""
import json
import os
import sys


def read_lines(path):
    """The JSON objects of the file's non-empty lines; exits naming the file and line of a bad one."""
    rows = []
    if not path:
        return rows
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as e:
                sys.exit("%s: %s:%d: not a JSON line (%s)" % (os.path.basename(sys.argv[0]), path, n, e))
    return rows
