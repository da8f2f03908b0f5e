"""mrseat.memo.Recent: the bounded caches of the per-run set-up."""
import threading

from mrseat.memo import Recent


def test_the_oldest_entry_goes_first_and_a_replaced_key_evicts_nothing():
    cache = Recent(2)
    cache.put("a", 1)
    cache.put("b", 2)
    cache.put("a", 3)  # replaced in place: both kept
    assert dict(cache) == {"a": 3, "b": 2}
    cache.put("c", 4)  # full: the first put ("a") goes
    assert dict(cache) == {"b": 2, "c": 4}


def test_threads_putting_at_once_never_exceed_the_bound():
    cache = Recent(8)

    def fill(base):
        for i in range(2000):
            cache.put((base, i), i)
            assert len(cache) <= 8

    threads = [threading.Thread(target=fill, args=(b,)) for b in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(cache) == 8
