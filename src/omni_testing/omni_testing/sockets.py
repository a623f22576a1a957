"""The UDP sockets a process has open, read from /proc (Linux): to check DDS stays on loopback."""
import ipaddress
import os
import socket
import struct


def _socket_inodes(pid):
    inodes = set()
    fd_dir = '/proc/%d/fd' % pid
    for fd in os.listdir(fd_dir):
        try:
            target = os.readlink(os.path.join(fd_dir, fd))
        except OSError:
            continue  # closed meanwhile
        if target.startswith('socket:['):
            inodes.add(int(target[8:-1]))
    return inodes


def _parse_address(hex_address, family):
    address, port = hex_address.split(':')
    raw = bytes.fromhex(address)
    if family == socket.AF_INET:
        packed = struct.pack('<I', struct.unpack('>I', raw)[0])
    else:  # /proc prints IPv6 as four host-order 32-bit words
        packed = b''.join(struct.pack('<I', struct.unpack('>I', raw[i:i + 4])[0])
                          for i in range(0, 16, 4))
    return ipaddress.ip_address(packed), int(port, 16)


def udp_sockets(pid):
    """``[(ip_address, port), ...]`` of the UDP (v4 and v6) sockets process ``pid`` holds."""
    inodes = _socket_inodes(pid)
    found = []
    for table, family in (('udp', socket.AF_INET), ('udp6', socket.AF_INET6)):
        try:
            with open('/proc/%d/net/%s' % (pid, table)) as f:
                rows = f.read().splitlines()[1:]
        except FileNotFoundError:
            continue
        for row in rows:
            fields = row.split()
            if int(fields[9]) in inodes:
                found.append(_parse_address(fields[1], family))
    return found


def outside_loopback(addresses):
    """Return the (address, port) pairs bound neither to a loopback nor to a multicast address."""
    return [(address, port) for address, port in addresses
            if not (address.is_loopback or address.is_multicast)]
