"""Counts the RTPS traffic in a loopback capture, as docs/across-machines.md's "Heartbeats on
loopback" measured it:

    timeout 2 tcpdump -i lo -w lo.pcap udp
    python3 benches/rtps_count.py lo.pcap

Prints datagrams per second by their submessage kinds (0x07 HEARTBEAT, 0x06
ACKNACK, 0x15 DATA, 0x09 INFO_TS, 0x0e INFO_DST) and heartbeats per second by
writer entity id (000002c2/000003c2/000004c2: the SEDP topics, publications and
subscriptions writers). Reads pcap files from a Linux `lo` capture only."""

import collections
import struct
import sys


def main(path):
    kinds, heartbeats = collections.Counter(), collections.Counter()
    first = last = None
    with open(path, "rb") as f:
        f.read(24)  # pcap file header
        while True:
            header = f.read(16)
            if len(header) < 16:
                break
            secs, usecs, length, _ = struct.unpack("<IIII", header)
            frame = f.read(length)
            t = secs + usecs * 1e-6
            first = first if first is not None else t
            last = t
            ip = frame[14:]  # lo's link header is Ethernet's
            udp = ip[(ip[0] & 15) * 4 :]
            rtps = udp[8:]
            if rtps[:4] != b"RTPS":
                continue
            i, seen = 20, []
            while i + 4 <= len(rtps):
                kind, flags = rtps[i], rtps[i + 1]
                order = "<" if flags & 1 else ">"
                size = struct.unpack(order + "H", rtps[i + 2 : i + 4])[0]
                body = rtps[i + 4 : i + 4 + size]
                seen.append(f"0x{kind:02x}")
                if kind == 0x07:
                    heartbeats[body[4:8].hex()] += 1
                i += 4 + size
                if size == 0:
                    break
            kinds[" ".join(seen)] += 1
    span = (last - first) if first is not None and last > first else 1.0
    print(f"{sum(kinds.values()) / span:.0f} RTPS datagrams/s over {span:.2f} s")
    for k, n in kinds.most_common(10):
        print(f"  {n / span:8.0f}/s  {k}")
    print("heartbeats/s by writer entity id:")
    for k, n in heartbeats.most_common(10):
        print(f"  {n / span:8.0f}/s  {k}")


if __name__ == "__main__":
    main(sys.argv[1])
