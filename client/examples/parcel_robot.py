#!/usr/bin/env python3
"""The parcel robot of docs/robots.md in Python (grpcio), over the same wire contract.

Plays SortParcel episodes (client/examples/parcel-tasks.json): asks for each subgoal, runs it
on its own controller (a few lines of simulation rendering camera frames), reports the result.
Needs the stubs protoc generates from proto/vlmhrl/v1/subgoal.proto on PYTHONPATH:
  protoc -Iproto --python_out=gen --grpc_out=gen \
         --plugin=protoc-gen-grpc=/usr/bin/grpc_python_plugin proto/vlmhrl/v1/subgoal.proto
  PYTHONPATH=gen python3 parcel_robot.py --server 127.0.0.1:50051 --episodes 5
"""
import argparse
import random
import time

import grpc
from vlmhrl.v1 import subgoal_pb2 as pb
from vlmhrl.v1 import subgoal_pb2_grpc as rpc

TASK = "SortParcel"
TRANSIENT = {grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED,
             grpc.StatusCode.RESOURCE_EXHAUSTED}


def frame(side, red, scanned, arm):
    """A raw RGB camera frame: grey floor, the parcel (its label colour once scanned), the arm."""
    colour = bytes([0xE0, 0x20, 0x20] if red else [0x20, 0x20, 0xE0]) if scanned else b"\x80\x50\x20"
    rows = []
    for y in range(side):
        row = bytearray(b"\x60" * side * 3)
        if side // 3 <= y < 2 * side // 3:
            row[side // 3 * 3:2 * side // 3 * 3] = colour * (2 * side // 3 - side // 3)
        if y == arm % side:
            row[0:side // 7 * 3] = b"\xff\x60\x60" * (side // 7)
        rows.append(bytes(row))
    image = pb.EncodedImage(data=b"".join(rows), encoding=pb.IMAGE_ENCODING_RAW_RGB,
                            width=side, height=side)
    return pb.Observation(image=image)


def call(method, request):
    """Retries transient failures, after the server's hint (grpc-retry-pushback-ms) if any."""
    for attempt in range(9):
        try:
            return method(request, timeout=5.0)
        except grpc.RpcError as e:
            if e.code() not in TRANSIENT or attempt == 8:
                raise
            hint = dict(e.trailing_metadata() or ()).get("grpc-retry-pushback-ms")
            time.sleep(int(hint) / 1000 if hint else 0.05 * 2 ** attempt)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--server", default="127.0.0.1:50051")
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--run-id", default="parcel-robot-py")
    args = ap.parse_args()
    stub = rpc.SubgoalServiceStub(grpc.insecure_channel(args.server))
    info = call(stub.GetServerInfo, pb.GetServerInfoRequest())
    task = next(t for t in info.tasks if t.name == TASK)
    side = task.observations.image_width
    print(f"task {TASK}: declared {task.declared}, goals {list(task.goals)}, {side}x{side} images")
    paid = 0.0
    for e in range(args.episodes):
        red, scanned, arm, ret = random.random() < 0.5, False, 0, 0.0
        history = pb.History(goal=task.goals[0], initial_observation=frame(side, red, False, 0))
        for seq in range(4):
            ask = pb.ProposeSubgoalRequest(episode_id=f"py-{e}", run_id=args.run_id,
                                           subgoal_seq=seq, task=pb.Task(name=TASK),
                                           history=history, training_enabled=True)
            nxt = call(stub.ProposeSubgoal, ask)
            scanned = scanned or nxt.subgoal_text == "scan the label"
            pushed = nxt.subgoal_text != "scan the label"
            right = (nxt.subgoal_text == "push it left") == red
            observations = []
            for _ in range(3):
                arm += 1
                observations.append(frame(side, red, scanned, arm))
            rec = history.subgoals.add(
                subgoal_seq=seq, subgoal_id=nxt.subgoal_id, subgoal_text=nxt.subgoal_text,
                skill=nxt.skill, start_step=arm - 3, end_step=arm, observations=observations,
                status=pb.SUBGOAL_STATUS_SUCCESS if right or not pushed else pb.SUBGOAL_STATUS_FAILURE,
                reward=1.0 if pushed and right else 0.0, policy_version=nxt.policy_version,
                log_prob=nxt.log_prob, value=nxt.value)
            ret += rec.reward
            done = pushed or seq == 3
            report = pb.ReportSubgoalResultRequest(episode_id=f"py-{e}", run_id=args.run_id,
                                                   record=rec, episode_done=done,
                                                   episode_return=ret, training_enabled=True)
            if seq == 0:
                report.start.task.name = TASK
                report.start.goal = history.goal
                report.start.initial_observation.CopyFrom(history.initial_observation)
            call(stub.ReportSubgoalResult, report)
            if done:
                break
        paid += ret
    print(f"episodes {args.episodes}, sorted right {100 * paid / max(1, args.episodes):.0f}%")


if __name__ == "__main__":
    main()
