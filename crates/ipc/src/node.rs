//! Nodes and ports: one place that opens services with the topics' QoS.

use std::fmt::Debug;

use iceoryx2::{
    port::{publisher::Publisher, subscriber::Subscriber},
    prelude::*,
};

use crate::topics::{Topic, TopicSet};

/// An iceoryx2 operation failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The node could not be created (no /dev/shm, wrong permissions, …).
    #[error("cannot create iceoryx2 node `{name}`: {message}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's error.
        message: String,
    },
    /// A service or port could not be opened.
    #[error("cannot open `{service}`: {message}")]
    Service {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        message: String,
    },
}

/// A node for process `name`, after cleaning up the resources of dead nodes (a process killed
/// with SIGKILL leaves them behind). iceoryx2's own signal handling is off: the launcher and
/// the processes handle SIGINT and SIGTERM themselves.
pub fn open_node(name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let err = |e: &dyn Debug| IpcError::Node {
        name: name.to_string(),
        message: format!("{e:?}"),
    };
    let node_name = NodeName::new(name).map_err(|e| err(&e))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| err(&e))?;
    let cleaned = node.try_cleanup_dead_nodes();
    if cleaned.cleanups > 0 || cleaned.failed_cleanups > 0 {
        tracing::info!(
            cleanups = cleaned.cleanups,
            failed = cleaned.failed_cleanups,
            "cleaned up dead iceoryx2 nodes"
        );
    }
    Ok(node)
}

/// The prefixes of every deployment with a status topic in shared memory (running, or left
/// behind by processes that were killed and not yet cleaned up), sorted.
pub fn deployments() -> Result<Vec<String>, IpcError> {
    let mut found = Vec::new();
    ipc::Service::list(Config::global_config(), |details| {
        let name = details.static_details.name().as_str();
        if let Some(prefix) = crate::topics::prefix_of(name, &crate::topics::STATUS) {
            found.push(prefix.to_string());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::Service {
        service: "ferroclimb/*".into(),
        message: format!("cannot list services: {e:?}"),
    })?;
    found.sort();
    found.dedup();
    Ok(found)
}

fn service<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    topics: &TopicSet,
    topic: &Topic,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>, IpcError> {
    let name = topics.service_name(topic);
    let err = |e: &dyn Debug| IpcError::Service {
        service: name.clone(),
        message: format!("{e:?}"),
    };
    let service_name = ServiceName::new(&name).map_err(|e| err(&e))?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .max_publishers(topic.max_publishers)
        .max_subscribers(topic.max_subscribers)
        .history_size(topic.history)
        .subscriber_max_buffer_size(topic.buffer)
        .open_or_create()
        .map_err(|e| err(&e))
}

/// A publisher of `T` on `topic`.
pub fn publisher<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    topics: &TopicSet,
    topic: &Topic,
) -> Result<Publisher<ipc::Service, T, ()>, IpcError> {
    let factory = service::<T>(node, topics, topic)?;
    factory.publisher_builder().create().map_err(|e| IpcError::Service {
        service: topics.service_name(topic),
        message: match e {
            iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => format!(
                "another process already publishes on it (it allows {}); a stray process holds the deployment's service ({e:?})",
                topic.max_publishers
            ),
            e => format!("{e:?}"),
        },
    })
}

/// The event service that wakes the subscribers of `topic`: `<topic's service>.wake`. On the
/// wall clock a waiting process sleeps on it instead of polling (each poll of a sleeping
/// real-time thread is a context switch, tens of µs of CPU in a VM); iceoryx2 0.10 can lose a
/// wake-up, so every wait on it is bounded and the subscriber is read after each.
fn wake_service(
    node: &Node<ipc::Service>,
    topics: &TopicSet,
    topic: &Topic,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
    let name = format!("{}.wake", topics.service_name(topic));
    let err = |e: &dyn Debug| IpcError::Service {
        service: name.clone(),
        message: format!("{e:?}"),
    };
    let service_name = ServiceName::new(&name).map_err(|e| err(&e))?;
    node.service_builder(&service_name)
        .event()
        .max_notifiers(topic.max_publishers.max(2))
        .max_listeners(topic.max_subscribers)
        .open_or_create()
        .map_err(|e| err(&e))
}

/// What the publisher of `topic` rings after each sample (see [`wake_service`]).
pub fn notifier(
    node: &Node<ipc::Service>,
    topics: &TopicSet,
    topic: &Topic,
) -> Result<iceoryx2::port::notifier::Notifier<ipc::Service>, IpcError> {
    wake_service(node, topics, topic)?
        .notifier_builder()
        .create()
        .map_err(|e| IpcError::Service {
            service: format!("{}.wake", topics.service_name(topic)),
            message: format!("{e:?}"),
        })
}

/// What a subscriber of `topic` sleeps on (see [`wake_service`]).
pub fn listener(
    node: &Node<ipc::Service>,
    topics: &TopicSet,
    topic: &Topic,
) -> Result<iceoryx2::port::listener::Listener<ipc::Service>, IpcError> {
    wake_service(node, topics, topic)?
        .listener_builder()
        .create()
        .map_err(|e| IpcError::Service {
            service: format!("{}.wake", topics.service_name(topic)),
            message: format!("{e:?}"),
        })
}

/// The services in shared memory under `prefix` (`ferroclimb/<prefix>/...`), sorted: empty
/// for a deployment that has not started.
pub fn services_under(prefix: &str) -> Result<Vec<String>, IpcError> {
    services_where(prefix, |_| true)
}

/// The node name of a tool that only listens to a deployment's topics (`topic echo`,
/// `top`): it holds services but takes no publisher, so a deployment may start beside it.
pub const LISTENER_NODES: [&str; 2] = ["ferroclimb-listen", "ferroclimb-top"];

/// The services under `prefix` that some process other than a listening tool
/// ([`LISTENER_NODES`]) holds, sorted: the ones a deployment must not start on. A service
/// whose nodes cannot be read counts as held.
pub fn services_held_under(prefix: &str) -> Result<Vec<String>, IpcError> {
    use iceoryx2::node::{NodeState, NodeView};
    let listener = |n: &NodeState<ipc::Service>| match n {
        NodeState::Alive(v) => v
            .details()
            .as_ref()
            .is_some_and(|d| LISTENER_NODES.contains(&d.name().as_str())),
        _ => false,
    };
    services_where(prefix, |details| {
        !details
            .dynamic_details
            .as_ref()
            .is_some_and(|d| d.nodes.iter().all(listener))
    })
}

/// The services under `prefix` whose details pass `keep`, sorted and without repeats.
fn services_where(
    prefix: &str,
    keep: impl Fn(&iceoryx2::service::ServiceDetails<ipc::Service>) -> bool,
) -> Result<Vec<String>, IpcError> {
    let head = format!("ferroclimb/{prefix}/");
    let mut found = Vec::new();
    ipc::Service::list(Config::global_config(), |details| {
        let name = details.static_details.name().as_str();
        if name.starts_with(&head) && keep(&details) {
            found.push(name.to_string());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::Service {
        service: format!("{head}*"),
        message: format!("cannot list services: {e:?}"),
    })?;
    found.sort();
    found.dedup();
    Ok(found)
}

/// A prefix segment no other process can guess: 64 bits from the OS's random source, in hex.
pub fn nonce() -> Result<String, IpcError> {
    use std::io::Read;
    let mut bytes = [0u8; 8];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .map_err(|e| IpcError::Service {
            service: "a fresh prefix".into(),
            message: format!("cannot read /dev/urandom: {e}"),
        })?;
    Ok(format!("{:016x}", u64::from_le_bytes(bytes)))
}

/// A subscriber of `T` on `topic`, buffering as many samples as the topic allows.
pub fn subscriber<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    topics: &TopicSet,
    topic: &Topic,
) -> Result<Subscriber<ipc::Service, T, ()>, IpcError> {
    let factory = service::<T>(node, topics, topic)?;
    factory
        .subscriber_builder()
        .buffer_size(topic.buffer)
        .create()
        .map_err(|e| IpcError::Service {
            service: topics.service_name(topic),
            message: format!("{e:?}"),
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{
        messages::{RobotState, Status, Text, mode},
        topics::{STATE, STATUS},
    };

    fn state(seq: u64) -> RobotState {
        RobotState {
            pose: [1.0, 2.0, 0.5],
            wheel_speed: [seq as f64; 6],
            ..RobotState::zeroed(seq, seq * 1_000_000)
        }
    }

    #[test]
    fn a_wake_up_ends_a_wait_early_and_a_wait_without_one_is_bounded() {
        let topics = TopicSet::unique("wake");
        let node = open_node("ferroclimb-test").unwrap();
        let listener = listener(&node, &topics, &STATE).unwrap();
        let notifier = notifier(&node, &topics, &STATE).unwrap();
        let t = std::time::Instant::now();
        listener
            .timed_wait(|_| {}, std::time::Duration::from_millis(50))
            .unwrap();
        assert!(
            t.elapsed() >= std::time::Duration::from_millis(50),
            "no wake-up: the bound"
        );
        notifier.notify().unwrap();
        let t = std::time::Instant::now();
        let woken = listener.timed_wait(|_| {}, std::time::Duration::from_secs(5)).unwrap();
        assert!(woken >= 1 && t.elapsed() < std::time::Duration::from_secs(1));
    }

    #[test]
    fn nonces_differ() {
        let (a, b) = (nonce().unwrap(), nonce().unwrap());
        assert_eq!(a.len(), 16);
        assert_ne!(a, b);
    }

    #[test]
    fn state_goes_from_a_publisher_to_a_subscriber_in_order() {
        let topics = TopicSet::unique("round-trip");
        let node = open_node("ferroclimb-test").unwrap();
        let subscriber = subscriber::<RobotState>(&node, &topics, &STATE).unwrap();
        let publisher = publisher::<RobotState>(&node, &topics, &STATE).unwrap();
        for k in 0..10 {
            publisher.send_copy(state(k)).unwrap();
        }
        let mut got = Vec::new();
        while let Some(sample) = subscriber.receive().unwrap() {
            got.push(*sample);
        }
        assert_eq!(got, (0..10).map(state).collect::<Vec<_>>());
    }

    #[test]
    fn prefixes_keep_deployments_apart() {
        let (a, b) = (TopicSet::unique("apart"), TopicSet::unique("apart"));
        let node = open_node("ferroclimb-test").unwrap();
        let sub_b = subscriber::<Status>(&node, &b, &STATUS).unwrap();
        let pub_a = publisher::<Status>(&node, &a, &STATUS).unwrap();
        let status = Status {
            seq: 1,
            stamp_ns: 0,
            mode: mode::SAFE_HOLD,
            reserved: 0,
            fault_tick: 7,
            fault: Text::new("x"),
            process: Text::new("ctrl"),
        };
        pub_a.send_copy(status).unwrap();
        assert!(sub_b.receive().unwrap().is_none());
    }

    #[test]
    fn a_deployment_is_listed_by_its_prefix() {
        let topics = TopicSet::unique("listed");
        let node = open_node("ferroclimb-test").unwrap();
        let _status = publisher::<Status>(&node, &topics, &STATUS).unwrap();
        let name = topics.service_name(&STATUS);
        let prefix = name.trim_start_matches("ferroclimb/").trim_end_matches("/status");
        assert!(deployments().unwrap().iter().any(|p| p == prefix));
    }

    #[test]
    fn a_second_publisher_on_a_single_publisher_topic_is_refused() {
        let topics = TopicSet::unique("one-publisher");
        let node = open_node("ferroclimb-test").unwrap();
        assert!(services_under(topics.prefix()).unwrap().is_empty());
        let _first = publisher::<RobotState>(&node, &topics, &STATE).unwrap();
        let err = publisher::<RobotState>(&node, &topics, &STATE).unwrap_err().to_string();
        assert!(
            err.starts_with(&format!(
                "cannot open `{}`: another process already publishes on it (it allows 1)",
                topics.service_name(&STATE)
            )),
            "{err}"
        );
        // The service is there for a launcher to find before it starts a deployment.
        assert_eq!(
            services_under(topics.prefix()).unwrap(),
            vec![topics.service_name(&STATE)]
        );
    }
}
