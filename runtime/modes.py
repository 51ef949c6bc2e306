"""Mode codes of hybrid elements, shared by the generated code and both runtimes.

The generated expressions compare an element's mode symbol with these integers (stored as
doubles); the C runtime uses the same numbers (``ptmc_runtime.c``).
"""

from __future__ import annotations

FREE = 0        # friction: capacity ≤ 0; one-way: overrunning; dog: disengaged; lash: gap
FORWARD = 1     # friction sliding with ω_rel > 0; lash: contact on the positive side
BACKWARD = 2    # friction sliding with ω_rel < 0; lash: contact on the negative side
STUCK = 3       # friction or one-way locked; dog engaged
ARMED = 4       # dog commanded to engage, waiting for ω_rel = 0

GAP, CONTACT_POS, CONTACT_NEG = FREE, FORWARD, BACKWARD
DISENGAGED, ENGAGED = FREE, STUCK


def mode_name(logic: str, mode: int) -> str:
    """The name of a mode in event logs: free, forward, backward, stuck, engaged,
    disengaged, contact, gap."""
    if logic == "lash":
        return "gap" if mode == GAP else "contact"
    if logic == "dog":
        return {ENGAGED: "engaged", ARMED: "armed"}.get(mode, "disengaged")
    if logic == "one_way":
        return "stuck" if mode == STUCK else "free"
    return {FREE: "free", FORWARD: "forward", BACKWARD: "backward", STUCK: "stuck"}[mode]


def locks_row(logic: str, mode: int) -> bool:
    """Whether the element's lockable row is active in this mode."""
    return logic != "lash" and mode == STUCK
