"""What a reader of the gate's verdict is shown of its notes: one line per kind of note."""
import re

#: A number in a note's words (an integer, a decimal, an exponent): what notes of one kind differ in.
NUMBER = re.compile(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?")


def one_line_per_kind(notes):
    """``(point or None, note)`` pairs with the notes of one kind (the same words, other numbers)
    folded into one: the first point's note, the count and the depths of all of them."""
    kinds = {}
    for point, note in notes:
        kinds.setdefault(NUMBER.sub("#", note), []).append((point, note))
    out = []
    for same in kinds.values():
        point, note = same[0]
        depths = [p.depth_m for p, _ in same if p is not None]
        if len(same) == 1 or len(depths) < len(same):
            out.extend(same)
            continue
        out.append((None, f"{len(same)} points at {min(depths):.2f} ... {max(depths):.2f} m: {note} (at "
                          f"{point.kind} {point.depth_m:.2f} m; each point's in --json)"))
    return out
