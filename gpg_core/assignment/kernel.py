"""The protocol's round for rows of robots, compiled (numba): one loop over the rows that every form calls.

gpg_core.assignment.protocol states the protocol and wraps this; here is its
arithmetic, row by row, so that one robot (robot_agent, a row of B = Q = 1)
and every robot of B scenes (gpg-eval, training) run the same compiled code at
a cost a robot can pay 50 times a second. Arguments are the arrays of
protocol.ProtocolState, Messages and the round's inputs; see protocol_round.
"""
from __future__ import annotations

import math

import numba
import numpy as np

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
MIX_2 = np.uint64(0x94D049BB133111EB)
DIGEST_BITS = 52
DIGEST_MASK = np.uint64((1 << DIGEST_BITS) - 1)
# A link never heard at all is marked gone after NEVER_HEARD_FACTOR x the silence limit of a known one (at start-up
# DDS may take a second to match a new reader: a robot merely not yet heard should not be written off), by an
# entry stamped NEVER_HEARD_STAMP s, before any stamp a robot makes (clocks start at 0), which its first entry beats.
NEVER_HEARD_FACTOR = 3.0
NEVER_HEARD_STAMP = -1.0


@numba.njit(cache=True)
def _mix(z):
    """splitmix64's finaliser (wrapping uint64 arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * MIX_1
    z = (z ^ (z >> np.uint64(27))) * MIX_2
    return z ^ (z >> np.uint64(31))


@numba.njit(cache=True)
def _float_part(z, x):
    """z mixed with float x: its mantissa and exponent (frexp), exact for every finite x, one value for 0 and -0."""
    mantissa, exponent = math.frexp(x)
    z = _mix(z ^ np.uint64(np.int64(mantissa * 9007199254740992.0)))
    return _mix(z ^ np.uint64(np.int64(exponent) + np.int64(4096)))


@numba.njit(cache=True)
def entry_hash_one(entry_id, stamp, gone, x, y, generation, claim):
    """int64 hash (DIGEST_BITS bits) of one entry with its robot id."""
    z = _mix(np.uint64(entry_id) * GOLDEN + np.uint64(1 if gone else 0))
    z = _float_part(z, stamp)
    z = _float_part(z, x)
    z = _float_part(z, y)
    z = _mix(z ^ np.uint64(generation))
    z = _mix(z ^ np.uint64(claim))
    return np.int64(z & DIGEST_MASK)


@numba.njit(cache=True)
def entry_hashes(ids, stamp, gone, x, y, generation, claim):
    """entry_hash_one over 1-D arrays of one length."""
    out = np.empty(ids.shape[0], dtype=np.int64)
    for i in range(ids.shape[0]):
        out[i] = entry_hash_one(ids[i], stamp[i], gone[i], x[i], y[i], generation[i], claim[i])
    return out


@numba.njit(cache=True)
def sync_token(digest, generation):
    """What two robots compare to know they hold one table: its digest with a hash of its generation XORed in."""
    salt = (np.uint64(generation) * GOLDEN) >> np.uint64(12)
    return np.int64(np.uint64(digest) ^ (salt & DIGEST_MASK))


@numba.njit(cache=True)
def _beats(s1, g1, x1, y1, n1, c1, s2, g2, x2, y2, n2, c2):
    """Entry 1 wins over entry 2: (stamp, gone, x, y, generation, claim) lexicographically greater."""
    if s1 != s2:
        return s1 > s2
    if g1 != g2:
        return g1
    if x1 != x2:
        return x1 > x2
    if y1 != y2:
        return y1 > y2
    if n1 != n2:
        return n1 > n2
    return c1 > c2


@numba.njit(cache=True)
def round_rows(now, round_now, keepalive, silent_after, listening, stall_counted, silence_factor, moved_m,
               late_moved_m, generation_base, occupied_m, claim_factor, claim_slack, v_max, seeing, check_claims,
               ids, epoch, generation, stamp, gone, xy, table_gen, claim, fresh, changed_at, digest, heard_at,
               heard_token, heard_round, unheard, last_check, longest_silence, cursor, quiet, state_round, planned,
               plan_goal, active, links, positions, goals,
               in_sent, in_epoch, in_generation, in_digest, in_listed, in_slot_id, in_stamp, in_gone, in_xy, in_gen,
               in_claim, delivered, hearable,
               out_sent, out_slot_id, out_stamp, out_gone, out_xy, out_gen, out_claim):
    """One round of every active row (protocol.protocol_round): hear and merge, every keepalive round mark the
    silent and the overdue gone, take up or start a generation, renew the own entry, count the round quiet or
    not, and fill the row's message (out_*, slot ids -1 where empty). hearable [B, Q, N]: the robots whose
    messages could reach the row now (a runtime's subscription to them matched); only their silence counts."""
    batch, rows, num_ids = stamp.shape
    slots = out_slot_id.shape[2]
    touched = np.zeros(num_ids, dtype=np.bool_)
    known_before = np.zeros(num_ids, dtype=np.bool_)
    alive_before = np.zeros(num_ids, dtype=np.bool_)
    linked = np.zeros(num_ids, dtype=np.bool_)
    keys = np.empty(num_ids, dtype=np.int64)
    for b in range(batch):
        for q in range(rows):
            if not active[b, q]:
                continue
            own = ids[b, q]
            in_ep = epoch[b, q] >= 0
            # a keep-alive round: the first this row runs at or past a multiple of keepalive (every such multiple
            # when it runs every round; a runtime whose timer is late or skips still keeps the pace)
            is_keepalive = round_now // keepalive > state_round[b, q] // keepalive
            changed = False
            touched[:] = False
            linked[:] = False
            for s in range(links.shape[2]):
                if links[b, q, s] >= 0:
                    linked[links[b, q, s]] = True
            heard_gen = np.int64(-1)

            # hear: any message proves its sender alive; those of this epoch over a link are used and merged
            for n in range(num_ids):
                if not (delivered[b, q, n] and in_sent[b, n]):
                    continue
                heard_at[b, q, n] = now
                if not in_ep or in_epoch[b, n] != epoch[b, q]:
                    continue
                names_me = False
                for s in range(in_listed.shape[2]):
                    if in_listed[b, n, s] == own:
                        names_me = True
                if not (linked[n] or names_me):
                    continue
                heard_token[b, q, n] = sync_token(in_digest[b, n], in_generation[b, n])
                heard_round[b, q, n] = round_now
                if in_generation[b, n] > heard_gen:
                    heard_gen = in_generation[b, n]
                for s in range(in_slot_id.shape[2]):
                    e = in_slot_id[b, n, s]
                    if e < 0:
                        continue
                    if _beats(in_stamp[b, n, s], in_gone[b, n, s], in_xy[b, n, s, 0], in_xy[b, n, s, 1],
                              in_gen[b, n, s], in_claim[b, n, s], stamp[b, q, e], gone[b, q, e], xy[b, q, e, 0],
                              xy[b, q, e, 1], table_gen[b, q, e], claim[b, q, e]):
                        _note(b, q, e, stamp, gone, touched, known_before, alive_before)
                        _write(b, q, e, in_stamp[b, n, s], in_gone[b, n, s], in_xy[b, n, s, 0], in_xy[b, n, s, 1],
                               in_gen[b, n, s], in_claim[b, n, s], stamp, gone, xy, table_gen, claim, fresh,
                               changed_at, digest, round_now)
                        changed = True

            if in_ep and is_keepalive:  # the silent and the overdue, every keepalive round
                period = listening * stall_counted
                elapsed = 0.0 if math.isnan(last_check[b, q]) else min(now - last_check[b, q], period)
                since = -np.inf if math.isnan(last_check[b, q]) else last_check[b, q]
                ended = 0.0
                for e in range(num_ids):
                    if heard_at[b, q, e] > since:
                        if unheard[b, q, e] > ended:
                            ended = unheard[b, q, e]
                        unheard[b, q, e] = 0.0
                    elif linked[e] and hearable[b, q, e]:
                        unheard[b, q, e] += elapsed
                if ended > longest_silence[b, q]:
                    longest_silence[b, q] = ended
                last_check[b, q] = now
                limit = max(silent_after, silence_factor * longest_silence[b, q])
                for e in range(num_ids):
                    if not linked[e] or gone[b, q, e] or e == own:
                        continue
                    if np.isfinite(stamp[b, q, e]):
                        if unheard[b, q, e] >= limit - 1e-9:
                            _note(b, q, e, stamp, gone, touched, known_before, alive_before)
                            _write(b, q, e, stamp[b, q, e], True, xy[b, q, e, 0], xy[b, q, e, 1], table_gen[b, q, e],
                                   claim[b, q, e], stamp, gone, xy, table_gen, claim, fresh, changed_at, digest,
                                   round_now)
                            changed = True
                    elif unheard[b, q, e] >= NEVER_HEARD_FACTOR * limit - 1e-9 and heard_at[b, q, e] == -np.inf:
                        # never heard at all (off, or dead from the start): an entry of its own, gone, older than
                        # any it makes itself, so its start goal is free and its first word revives it
                        _note(b, q, e, stamp, gone, touched, known_before, alive_before)
                        _write(b, q, e, NEVER_HEARD_STAMP, True, positions[b, e, 0], positions[b, e, 1], np.int64(0),
                               np.int64(-1), stamp, gone, xy, table_gen, claim, fresh, changed_at, digest, round_now)
                        changed = True
                if check_claims:
                    changed |= _overdue(b, q, now, occupied_m, claim_factor, claim_slack, v_max, seeing, ids,
                                        generation, stamp, gone, xy, table_gen, claim, fresh, changed_at, digest,
                                        round_now, positions, goals, touched, known_before, alive_before)

            # members changed: a robot (not itself) became known, or gone, or alive again, in this round; one
            # that became known with an entry of this row's generation is a late part of its flood (`late`)
            new_gen = max(generation[b, q], heard_gen)
            members = False
            late = False
            for e in range(num_ids):
                if touched[e] and e != own:
                    alive = np.isfinite(stamp[b, q, e]) and not gone[b, q, e]
                    if (not known_before[e]) and alive and table_gen[b, q, e] == new_gen:
                        late = True
                    elif (not known_before[e]) or alive != alive_before[e]:
                        members = True

            # a generation: taken up from a greater one heard; started where a robot that has planned learns of
            # such a change once it has moved from its entry (of a late entry of its own generation, once it has
            # moved late_moved_m: until then it plans anew within the generation)
            dx = positions[b, own, 0] - xy[b, q, own, 0]
            dy = positions[b, own, 1] - xy[b, q, own, 1]
            moved_by = math.sqrt(dx * dx + dy * dy)
            moved = moved_by > moved_m
            if in_ep and planned[b, q] and ((members and moved) or (late and moved_by > late_moved_m)):
                new_gen = (new_gen // generation_base + 1) * generation_base + own
            advanced = in_ep and new_gen > generation[b, q]
            if in_ep:
                generation[b, q] = new_gen

            # own entry: made where it stands at the epoch's first round, when gone, at a new generation;
            # re-stamped where it was when the goal it holds differs from its entry's claim
            if in_ep:
                held = plan_goal[b, q] if planned[b, q] else np.int64(-1)
                known = np.isfinite(stamp[b, q, own])
                renew = (not known) or gone[b, q, own] or advanced
                if renew or claim[b, q, own] != held:
                    new_stamp = now if not known else max(now, np.nextafter(stamp[b, q, own], np.inf))
                    x = positions[b, own, 0] if renew else xy[b, q, own, 0]
                    y = positions[b, own, 1] if renew else xy[b, q, own, 1]
                    _write(b, q, own, new_stamp, False, x, y, generation[b, q], held, stamp, gone, xy, table_gen,
                           claim, fresh, changed_at, digest, round_now)
                    changed = True

            token = sync_token(digest[b, q], generation[b, q])
            out_of_sync = False
            if in_ep:
                for e in range(num_ids):
                    if heard_round[b, q, e] >= round_now - keepalive and heard_token[b, q, e] != token:
                        out_of_sync = True
                        break
                # a link never heard, while the robot is new to the goal list (it may be starting up, or its
                # messages not yet matched): not quiet, for up to silent_after_s
                if now - stamp[b, q, own] < silent_after:
                    for e in range(num_ids):
                        if linked[e] and heard_at[b, q, e] == -np.inf:
                            out_of_sync = True
                            break
            quiet[b, q] = 0 if (changed or out_of_sync) else quiet[b, q] + 1
            state_round[b, q] = round_now

            # the message: fresh entries oldest change first, then (out of sync, keepalive rounds) the rotation
            has_fresh = False
            for e in range(num_ids):
                if fresh[b, q, e] and np.isfinite(stamp[b, q, e]):
                    has_fresh = True
                    break
            sends = in_ep and (has_fresh or is_keepalive)
            out_sent[b, q] = sends
            if not sends:
                continue
            repairing = out_of_sync and is_keepalive
            rotation = np.int64(1) << np.int64(50)
            for e in range(num_ids):
                if not np.isfinite(stamp[b, q, e]):
                    keys[e] = np.iinfo(np.int64).max
                elif fresh[b, q, e]:
                    keys[e] = changed_at[b, q, e] * num_ids + e
                elif repairing:
                    keys[e] = rotation + (e - cursor[b, q]) % num_ids
                else:
                    keys[e] = np.iinfo(np.int64).max
            order = np.argsort(keys, kind="mergesort")
            last_rotated = np.int64(-1)
            for s in range(min(slots, num_ids)):
                e = order[s]
                if keys[e] == np.iinfo(np.int64).max:
                    break
                out_slot_id[b, q, s] = e
                out_stamp[b, q, s] = stamp[b, q, e]
                out_gone[b, q, s] = gone[b, q, e]
                out_xy[b, q, s, 0] = xy[b, q, e, 0]
                out_xy[b, q, s, 1] = xy[b, q, e, 1]
                out_gen[b, q, s] = table_gen[b, q, e]
                out_claim[b, q, s] = claim[b, q, e]
                if fresh[b, q, e]:
                    fresh[b, q, e] = False
                else:
                    last_rotated = e
            if last_rotated >= 0:
                cursor[b, q] = (last_rotated + 1) % num_ids


@numba.njit(cache=True)
def _note(b, q, e, stamp, gone, touched, known_before, alive_before):
    """Remember entry e's state before the round's first write to it."""
    if not touched[e]:
        touched[e] = True
        known_before[e] = np.isfinite(stamp[b, q, e])
        alive_before[e] = known_before[e] and not gone[b, q, e]


@numba.njit(cache=True)
def _write(b, q, e, new_stamp, new_gone, x, y, new_gen, new_claim, stamp, gone, xy, table_gen, claim, fresh,
           changed_at, digest, round_now):
    """Write entry e of row (b, q) and keep its digest: XOR out the old entry's hash (if known), XOR in the new."""
    if np.isfinite(stamp[b, q, e]):
        digest[b, q] ^= entry_hash_one(e, stamp[b, q, e], gone[b, q, e], xy[b, q, e, 0], xy[b, q, e, 1],
                                       table_gen[b, q, e], claim[b, q, e])
    digest[b, q] ^= entry_hash_one(e, new_stamp, new_gone, x, y, new_gen, new_claim)
    stamp[b, q, e], gone[b, q, e], xy[b, q, e, 0], xy[b, q, e, 1] = new_stamp, new_gone, x, y
    table_gen[b, q, e], claim[b, q, e] = new_gen, new_claim
    fresh[b, q, e] = True
    changed_at[b, q, e] = round_now


@numba.njit(cache=True)
def _overdue(b, q, now, occupied_m, claim_factor, claim_slack, v_max, seeing, ids, generation, stamp, gone, xy,
             table_gen, claim, fresh, changed_at, digest, round_now, positions, goals, touched, known_before,
             alive_before):
    """Mark gone the live entries of other generations whose claim row (b, q) sees unkept long after it should
    have been kept (protocol._overdue_claims); True if it marked any."""
    marked = False
    own = ids[b, q]
    goal_count = goals.shape[1]
    for e in range(stamp.shape[2]):
        c = claim[b, q, e]
        if not (np.isfinite(stamp[b, q, e]) and not gone[b, q, e] and 0 <= c < goal_count
                and table_gen[b, q, e] != generation[b, q]):
            continue
        gx, gy = goals[b, c, 0], goals[b, c, 1]
        ox, oy = positions[b, own, 0] - gx, positions[b, own, 1] - gy
        if math.sqrt(ox * ox + oy * oy) > seeing:
            continue
        run_x, run_y = xy[b, q, e, 0] - gx, xy[b, q, e, 1] - gy
        due = stamp[b, q, e] + claim_factor * math.sqrt(run_x * run_x + run_y * run_y) / v_max + claim_slack
        if now < due:
            continue
        empty = True
        for j in range(positions.shape[1]):
            px, py = positions[b, j, 0] - gx, positions[b, j, 1] - gy
            if px * px + py * py <= occupied_m * occupied_m:
                empty = False
                break
        if empty:
            _note(b, q, e, stamp, gone, touched, known_before, alive_before)
            _write(b, q, e, stamp[b, q, e], True, xy[b, q, e, 0], xy[b, q, e, 1], table_gen[b, q, e], c, stamp,
                   gone, xy, table_gen, claim, fresh, changed_at, digest, round_now)
            marked = True
    return marked
