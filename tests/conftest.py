import os

# torch's default thread pool is ~25x slower on this shared 2-core machine; every test runs single-threaded
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
