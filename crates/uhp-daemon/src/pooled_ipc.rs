//! iceoryx2's `ipc` service with one change, so that a publish in steady
//! state makes no heap allocation: each loan's shared state (the
//! service's `ArcThreadSafetyPolicy`, an `Rc` in `ipc::Service`) lives in a
//! block that is recycled on its thread instead of freed.
//!
//! Every other associated type is `ipc::Service`'s, so the shared memory,
//! the connections and the events are the same files: a subscriber of plain
//! `ipc::Service` (Rust, C, C++, Python) sees the daemon's service
//! (`tests/pooled_ipc.rs` checks it).

use core::alloc::Layout;
use core::cell::{Cell, RefCell};
use core::fmt::Debug;
use core::marker::PhantomData;
use core::ops::Deref;
use core::ptr::NonNull;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::arc_sync_policy::{ArcSyncPolicy, ArcSyncPolicyCreationError, LockGuard};
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::*;

/// `ipc::Service` with [`PooledRc`] as its thread-safety policy.
#[derive(Debug, Clone)]
pub struct PooledIpc {}

impl iceoryx2::service::Service for PooledIpc {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    type Event = event::recommended::Ipc;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = PooledRc<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<PooledIpc> for PooledIpc {}

/// Blocks kept per thread; more than that outstanding at once are freed.
/// The publisher holds at most a few loans (one per publish here).
const POOL_BLOCKS: usize = 32;

/// Freed blocks of this thread, with their layouts.
struct Pool(Vec<(Layout, NonNull<u8>)>);

impl Drop for Pool {
    fn drop(&mut self) {
        for (l, p) in self.0.drain(..) {
            // SAFETY: allocated by `std::alloc::alloc` with layout `l`.
            unsafe { std::alloc::dealloc(p.as_ptr(), l) }
        }
    }
}

thread_local! {
    static FREE: RefCell<Pool> = RefCell::new(Pool(Vec::with_capacity(POOL_BLOCKS)));
}

fn take_block(l: Layout) -> Option<NonNull<u8>> {
    FREE.try_with(|f| {
        let mut f = f.try_borrow_mut().ok()?;
        let i = f.0.iter().rposition(|(bl, _)| *bl == l)?;
        Some(f.0.swap_remove(i).1)
    })
    .ok()
    .flatten()
}

/// Keep the block for the next `new` of its layout (or free it).
///
/// # Safety
/// `p` was allocated by `std::alloc::alloc` with layout `l` and is unused.
unsafe fn give_block(l: Layout, p: NonNull<u8>) {
    let kept = FREE
        .try_with(|f| match f.try_borrow_mut() {
            Ok(mut f) if f.0.len() < POOL_BLOCKS => {
                f.0.push((l, p));
                true
            }
            _ => false,
        })
        .unwrap_or(false);
    if !kept {
        // SAFETY: the caller's contract.
        unsafe { std::alloc::dealloc(p.as_ptr(), l) }
    }
}

struct RcBox<T> {
    strong: Cell<usize>,
    value: T,
}

/// A single-threaded reference count (as `Rc`) whose block comes from and
/// goes back to its thread's pool. Not `Send`, as `ipc::Service`'s policy.
pub struct PooledRc<T: Send + Debug + Abandonable> {
    ptr: NonNull<RcBox<T>>,
    _owns: PhantomData<RcBox<T>>,
}

impl<T: Send + Debug + Abandonable> PooledRc<T> {
    fn rc_box(&self) -> &RcBox<T> {
        // SAFETY: the block lives while a PooledRc points to it.
        unsafe { self.ptr.as_ref() }
    }
}

impl<T: Send + Debug + Abandonable> Debug for PooledRc<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_tuple("PooledRc")
            .field(&self.rc_box().value)
            .finish()
    }
}

impl<T: Send + Debug + Abandonable> Clone for PooledRc<T> {
    fn clone(&self) -> Self {
        let s = &self.rc_box().strong;
        s.set(s.get() + 1);
        PooledRc {
            ptr: self.ptr,
            _owns: PhantomData,
        }
    }
}

impl<T: Send + Debug + Abandonable> Drop for PooledRc<T> {
    fn drop(&mut self) {
        let s = &self.rc_box().strong;
        s.set(s.get() - 1);
        if s.get() == 0 {
            // SAFETY: the last reference: drop the value, then reuse the block.
            unsafe {
                core::ptr::drop_in_place(&mut (*self.ptr.as_ptr()).value);
                give_block(Layout::new::<RcBox<T>>(), self.ptr.cast());
            }
        }
    }
}

impl<T: Send + Debug + Abandonable> Abandonable for PooledRc<T> {
    /// As `ipc::Service`'s policy: the last reference abandons the value
    /// (its block is leaked), any other only lets go of its count.
    unsafe fn abandon_in_place(mut this: NonNull<Self>) {
        // SAFETY: the caller's contract (a valid, not yet dropped Self).
        let this = unsafe { this.as_mut() };
        if this.rc_box().strong.get() == 1 {
            unsafe { T::abandon_in_place(NonNull::from(&mut (*this.ptr.as_ptr()).value)) };
        } else {
            unsafe { core::ptr::drop_in_place(this) };
        }
    }
}

/// Access to the value for as long as the `PooledRc` is borrowed.
pub struct Guard<'parent, T>(&'parent T);

impl<T> Deref for Guard<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.0
    }
}

impl<'parent, T: Send + Debug + Abandonable> LockGuard<'parent, T> for Guard<'parent, T> {}

impl<T: Send + Debug + Abandonable> ArcSyncPolicy<T> for PooledRc<T> {
    type LockGuard<'parent>
        = Guard<'parent, T>
    where
        Self: 'parent,
        T: 'parent;

    fn new(value: T) -> Result<Self, ArcSyncPolicyCreationError> {
        let l = Layout::new::<RcBox<T>>();
        let block = match take_block(l) {
            Some(b) => b,
            // SAFETY: RcBox holds a usize: the layout is not zero-sized.
            None => NonNull::new(unsafe { std::alloc::alloc(l) })
                .ok_or(ArcSyncPolicyCreationError::InsufficientResources)?,
        };
        let ptr = block.cast::<RcBox<T>>();
        // SAFETY: an unused block of RcBox<T>'s layout.
        unsafe {
            ptr.as_ptr().write(RcBox {
                strong: Cell::new(1),
                value,
            })
        };
        Ok(PooledRc {
            ptr,
            _owns: PhantomData,
        })
    }

    fn lock(&self) -> Guard<'_, T> {
        Guard(&self.rc_box().value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
    use std::sync::Arc;

    #[derive(Debug)]
    struct Probe(Arc<AtomicU32>);
    impl Drop for Probe {
        fn drop(&mut self) {
            self.0.fetch_add(1, Relaxed);
        }
    }
    impl Abandonable for Probe {
        unsafe fn abandon_in_place(_: NonNull<Self>) {}
    }

    #[test]
    fn the_value_is_dropped_once_with_the_last_reference_and_its_block_reused() {
        let drops = Arc::new(AtomicU32::new(0));
        let a = PooledRc::new(Probe(drops.clone())).unwrap();
        let first = a.ptr.cast::<u8>();
        let b = a.clone();
        let value: &Probe = &b.lock();
        assert_eq!(value.0.load(Relaxed), 0);
        drop(a);
        assert_eq!(drops.load(Relaxed), 0);
        drop(b);
        assert_eq!(drops.load(Relaxed), 1);
        let c = PooledRc::new(Probe(drops.clone())).unwrap();
        assert_eq!(c.ptr.cast::<u8>(), first, "the freed block is taken again");
        drop(c);
        assert_eq!(drops.load(Relaxed), 2);
    }

    #[test]
    fn more_blocks_than_the_pool_keeps_are_freed() {
        let drops = Arc::new(AtomicU32::new(0));
        let many: Vec<_> = (0..2 * POOL_BLOCKS)
            .map(|_| PooledRc::new(Probe(drops.clone())).unwrap())
            .collect();
        drop(many);
        assert_eq!(drops.load(Relaxed), 2 * POOL_BLOCKS as u32);
        let kept = FREE.with(|f| f.borrow().0.len());
        assert!(kept <= POOL_BLOCKS, "{kept} blocks kept");
    }
}
