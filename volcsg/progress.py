"""Progress bars on stderr for work that takes more than a second (tqdm)."""
import sys

from tqdm import tqdm


def progress_bar(items, desc, enabled=True, total=None):
    """Wrap ``items`` in a bar that appears only after one second of work."""
    return tqdm(items, desc=desc, disable=not enabled, delay=1.0, file=sys.stderr, total=total,
                leave=False, dynamic_ncols=True)
