// child.h: run a measurement in its own process.
//
// Peak RSS is per process, and a forked child of a process whose TBB pool already runs
// gets one thread only: so every measurement forks first and does all its work in the
// child, which sends back a trivially copyable result through a pipe.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <stdexcept>
#include <type_traits>

template <typename R, typename Fn>
R inChild(Fn fn) {
    static_assert(std::is_trivially_copyable_v<R>, "results cross a pipe");
    int fd[2];
    if (pipe(fd) != 0) throw std::runtime_error("pipe failed");
    const pid_t pid = fork();
    if (pid == 0) {
        close(fd[0]);
        const R r = fn();
        const bool ok = write(fd[1], &r, sizeof r) == ssize_t(sizeof r);
        _exit(ok ? 0 : 1);
    }
    close(fd[1]);
    R r{};
    const bool ok = read(fd[0], &r, sizeof r) == ssize_t(sizeof r);
    close(fd[0]);
    int status = 0;
    waitpid(pid, &status, 0);
    if (!ok || status != 0) throw std::runtime_error("benchmark child failed");
    return r;
}
