// An LD_PRELOAD library for the I/O fault tests: while the file named by SKYPROBE_FAULT_CONTROL
// holds "ENOSPC" or "EIO", open (for writing), write, fsync and rename of files whose path starts
// with SKYPROBE_FAULT_PREFIX fail with that errno, as a full or failing disk would answer. Any
// other content (or no file) lets every call through. The control file is read at most every
// 50 ms, so a test can start and stop the fault while the daemon runs.
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <time.h>
#include <unistd.h>

namespace {

constexpr int MAX_TRACKED_FDS = 65536;

template <typename Fn>
Fn next(const char* name) {
    return reinterpret_cast<Fn>(dlsym(RTLD_NEXT, name));
}

pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
unsigned char tracked[MAX_TRACKED_FDS];  // 1: the fd is a file under the prefix
int fault_errno;
timespec checked_at;

int now_after(const timespec* then, long ms) {
    timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    const long elapsed = (now.tv_sec - then->tv_sec) * 1000 + (now.tv_nsec - then->tv_nsec) / 1000000;
    return elapsed >= ms;
}

// The errno to inject now (0: none).
int current_fault() {
    pthread_mutex_lock(&lock);
    if (checked_at.tv_sec == 0 || now_after(&checked_at, 50)) {
        clock_gettime(CLOCK_MONOTONIC, &checked_at);
        fault_errno = 0;
        const char* control = getenv("SKYPROBE_FAULT_CONTROL");
        if (control) {
            const int fd = next<int (*)(const char*, int, ...)>("open")(control, O_RDONLY | O_CLOEXEC);
            if (fd >= 0) {
                char text[16] = {0};
                (void)::read(fd, text, sizeof text - 1);
                next<int (*)(int)>("close")(fd);
                if (strncmp(text, "ENOSPC", 6) == 0) fault_errno = ENOSPC;
                if (strncmp(text, "EIO", 3) == 0) fault_errno = EIO;
            }
        }
    }
    const int e = fault_errno;
    pthread_mutex_unlock(&lock);
    return e;
}

int under_prefix(const char* path) {
    const char* prefix = getenv("SKYPROBE_FAULT_PREFIX");
    return prefix && path && strncmp(path, prefix, strlen(prefix)) == 0;
}

int fd_tracked(int fd) { return fd >= 0 && fd < MAX_TRACKED_FDS && tracked[fd]; }

void track(int fd, const char* path) {
    if (fd >= 0 && fd < MAX_TRACKED_FDS) tracked[fd] = (unsigned char)under_prefix(path);
}

int open_common(const char* name, bool at, int dirfd, const char* path, int flags, mode_t mode) {
    const int writing = (flags & (O_WRONLY | O_RDWR | O_CREAT)) != 0;
    if (writing && (dirfd == AT_FDCWD || path[0] == '/') && under_prefix(path)) {
        const int e = current_fault();
        if (e) {
            errno = e;
            return -1;
        }
    }
    int fd;
    if (!at) {
        fd = next<int (*)(const char*, int, ...)>(name)(path, flags, mode);
    } else {
        fd = next<int (*)(int, const char*, int, ...)>(name)(dirfd, path, flags, mode);
    }
    track(fd, path);
    return fd;
}

}  // namespace

extern "C" {

#define MODE_ARG(flags)                    \
    mode_t mode = 0;                       \
    if ((flags) & (O_CREAT | O_TMPFILE)) { \
        va_list ap;                        \
        va_start(ap, flags);               \
        mode = (mode_t)va_arg(ap, int);    \
        va_end(ap);                        \
    }

int open(const char* path, int flags, ...) {
    MODE_ARG(flags);
    return open_common("open", false, AT_FDCWD, path, flags, mode);
}
int open64(const char* path, int flags, ...) {
    MODE_ARG(flags);
    return open_common("open64", false, AT_FDCWD, path, flags, mode);
}
int openat(int dirfd, const char* path, int flags, ...) {
    MODE_ARG(flags);
    return open_common("openat", true, dirfd, path, flags, mode);
}
int openat64(int dirfd, const char* path, int flags, ...) {
    MODE_ARG(flags);
    return open_common("openat64", true, dirfd, path, flags, mode);
}

int close(int fd) {
    static const auto real = next<int (*)(int)>("close");
    if (fd >= 0 && fd < MAX_TRACKED_FDS) tracked[fd] = 0;
    return real(fd);
}

#define FAIL_IF_TRACKED(fd)            \
    if (fd_tracked(fd)) {              \
        const int e = current_fault(); \
        if (e) {                       \
            errno = e;                 \
            return -1;                 \
        }                              \
    }

ssize_t write(int fd, const void* buf, size_t n) {
    static const auto real = next<ssize_t (*)(int, const void*, size_t)>("write");
    FAIL_IF_TRACKED(fd);
    return real(fd, buf, n);
}
ssize_t pwrite64(int fd, const void* buf, size_t n, off_t at) {
    static const auto real = next<ssize_t (*)(int, const void*, size_t, off_t)>("pwrite64");
    FAIL_IF_TRACKED(fd);
    return real(fd, buf, n, at);
}
ssize_t pwrite(int fd, const void* buf, size_t n, off_t at) {
    static const auto real = next<ssize_t (*)(int, const void*, size_t, off_t)>("pwrite");
    FAIL_IF_TRACKED(fd);
    return real(fd, buf, n, at);
}
int fsync(int fd) {
    static const auto real = next<int (*)(int)>("fsync");
    FAIL_IF_TRACKED(fd);
    return real(fd);
}
int fdatasync(int fd) {
    static const auto real = next<int (*)(int)>("fdatasync");
    FAIL_IF_TRACKED(fd);
    return real(fd);
}
int rename(const char* from, const char* to) {
    static const auto real = next<int (*)(const char*, const char*)>("rename");
    if (under_prefix(to)) {
        const int e = current_fault();
        if (e) {
            errno = e;
            return -1;
        }
    }
    return real(from, to);
}

}  // extern "C"
