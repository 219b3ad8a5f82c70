"""A stand-in for the real-time benchmark's graph process (spawned, so importable by name):
waits for stop on its pipe's end as ``_graph_process`` does, then sends a summary."""
import time


def wait_for_stop(conn):
    from semantic_vtr.bench.graph_repeat import _PipeStop
    stop = _PipeStop(conn)
    while not stop.is_set():
        time.sleep(0.01)
    conn.send({'graph': {'stopped': True}})
