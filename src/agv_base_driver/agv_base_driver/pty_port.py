"""
The simulator's end of a pseudo-terminal: plug (new pty + stable symlink) and unplug.

No ROS here. The simulator keeps its own handle on the slave side open so that reading the
master never fails while no host is attached; unplugging closes both ends, which the host sees
as a hang-up, exactly like a USB serial adapter being pulled.
"""
import errno
import fcntl
import os
import tty


class LinkPathError(RuntimeError):
    """The requested symlink path is occupied by something that is not a symlink."""


class PtyPort:
    def __init__(self, link_path=''):
        self.link_path = link_path
        self.master = None
        self._slave = None
        self.slave_path = ''
        if link_path and os.path.lexists(link_path) and not os.path.islink(link_path):
            # Never replace a real file or device somebody put there.
            raise LinkPathError('%s exists and is not a symlink; refusing to replace it'
                                % link_path)

    @property
    def plugged(self):
        return self.master is not None

    def plug(self):
        if self.plugged:
            return self.slave_path
        master, slave = os.openpty()
        tty.setraw(slave)  # binary protocol: no echo, no CR/LF translation, no signals
        flags = fcntl.fcntl(master, fcntl.F_GETFL)
        fcntl.fcntl(master, fcntl.F_SETFL, flags | os.O_NONBLOCK)
        self.master, self._slave = master, slave
        self.slave_path = os.ttyname(slave)
        if self.link_path:
            temporary = '%s.tmp-%d' % (self.link_path, os.getpid())
            os.symlink(self.slave_path, temporary)
            os.replace(temporary, self.link_path)  # atomic: the host never sees a half-made link
        return self.slave_path

    def unplug(self):
        if not self.plugged:
            return
        if self.link_path and os.path.islink(self.link_path) \
                and os.readlink(self.link_path) == self.slave_path:
            os.unlink(self.link_path)
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self.master = self._slave = None

    def read(self):
        if not self.plugged:
            return b''
        try:
            return os.read(self.master, 4096)
        except BlockingIOError:
            return b''
        except OSError as exc:
            if exc.errno == errno.EIO:
                return b''
            raise

    def write(self, data):
        if not self.plugged or not data:
            return
        try:
            os.write(self.master, data)
        except BlockingIOError:
            pass  # nobody is reading: a real UART would overrun (drop the bytes) too
        except OSError as exc:
            if exc.errno != errno.EIO:
                raise

    def close(self):
        self.unplug()
