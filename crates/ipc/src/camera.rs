//! The camera-frame topic: 1 MiB frames published zero-copy (the producer writes the pixels
//! straight into shared memory, subscribers read them in place).

use iceoryx2::{
    port::{publisher::Publisher, subscriber::Subscriber},
    prelude::*,
};

use crate::{
    node::IpcError,
    topics::{Topic, TopicSet},
};

/// Bytes of one frame: 1024 × 1024 mono8.
pub const FRAME_BYTES: usize = 1 << 20;

/// Camera frames, camera → consumers. Frames are big, so few are in flight: every
/// subscriber slot costs `buffer` MiB of shared memory up front.
pub const CAMERA: Topic = Topic {
    name: "camera",
    max_publishers: 1,
    max_subscribers: 2,
    history: 0,
    buffer: 2,
};

/// What a frame is; the pixels are the sample's payload.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("ferroclimb::CameraHeader")]
pub struct CameraHeader {
    /// Frame number.
    pub seq: u64,
    /// Exposure time stamp, ns.
    pub stamp_ns: u64,
    /// The control tick it was exposed at.
    pub exposed: u64,
    /// The control tick it was delivered at (after the camera's latency).
    pub delivered: u64,
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Bytes per row.
    pub stride: u32,
    /// Pixel encoding: [`MONO8`].
    pub encoding: u32,
}

/// One byte per pixel, grey.
pub const MONO8: u32 = 0;

type Factory = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], CameraHeader>;

fn service(node: &Node<ipc::Service>, topics: &TopicSet) -> Result<Factory, IpcError> {
    let name = topics.service_name(&CAMERA);
    let err = |e: &dyn std::fmt::Debug| IpcError::Service {
        service: name.clone(),
        message: format!("{e:?}"),
    };
    let service_name = ServiceName::new(&name).map_err(|e| err(&e))?;
    node.service_builder(&service_name)
        .publish_subscribe::<[u8]>()
        .user_header::<CameraHeader>()
        .max_publishers(CAMERA.max_publishers)
        .max_subscribers(CAMERA.max_subscribers)
        .history_size(CAMERA.history)
        .subscriber_max_buffer_size(CAMERA.buffer)
        .open_or_create()
        .map_err(|e| err(&e))
}

/// A publisher of frames of up to [`FRAME_BYTES`].
pub fn publisher(
    node: &Node<ipc::Service>,
    topics: &TopicSet,
) -> Result<Publisher<ipc::Service, [u8], CameraHeader>, IpcError> {
    service(node, topics)?
        .publisher_builder()
        .initial_max_slice_len(FRAME_BYTES)
        .max_loaned_samples(1)
        .create()
        .map_err(|e| IpcError::Service {
            service: topics.service_name(&CAMERA),
            message: format!("{e:?}"),
        })
}

/// A subscriber of frames.
pub fn subscriber(
    node: &Node<ipc::Service>,
    topics: &TopicSet,
) -> Result<Subscriber<ipc::Service, [u8], CameraHeader>, IpcError> {
    service(node, topics)?
        .subscriber_builder()
        .buffer_size(CAMERA.buffer)
        .create()
        .map_err(|e| IpcError::Service {
            service: topics.service_name(&CAMERA),
            message: format!("{e:?}"),
        })
}

/// Loans a frame of [`FRAME_BYTES`] in shared memory, lets `pixel(i)` write byte i in place,
/// and sends it; returns how many subscribers got it.
pub fn send_frame(
    publisher: &Publisher<ipc::Service, [u8], CameraHeader>,
    header: CameraHeader,
    pixel: impl FnMut(usize) -> u8,
) -> Result<usize, String> {
    let mut sample = publisher.loan_slice_uninit(FRAME_BYTES).map_err(|e| format!("{e:?}"))?;
    *sample.user_header_mut() = header;
    let sample = sample.write_from_fn(pixel);
    sample.send().map_err(|e| format!("{e:?}"))
}

/// Sends `pixels` (a frame of `header.height` rows of `header.stride` bytes, at most
/// [`FRAME_BYTES`]) as one sample: one copy, from the camera's buffer into shared memory.
pub fn send_pixels(
    publisher: &Publisher<ipc::Service, [u8], CameraHeader>,
    header: CameraHeader,
    pixels: &[u8],
) -> Result<usize, String> {
    if pixels.len() > FRAME_BYTES {
        return Err(format!(
            "a frame of {} bytes does not fit the camera topic's {FRAME_BYTES}",
            pixels.len()
        ));
    }
    let mut sample = publisher
        .loan_slice_uninit(pixels.len())
        .map_err(|e| format!("{e:?}"))?;
    *sample.user_header_mut() = header;
    let sample = sample.write_from_slice(pixels);
    sample.send().map_err(|e| format!("{e:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::open_node;

    #[test]
    fn a_frame_arrives_whole_with_its_header() {
        let topics = TopicSet::unique("camera");
        let node = open_node("ferroclimb-test").unwrap();
        let sub = subscriber(&node, &topics).unwrap();
        let publisher = publisher(&node, &topics).unwrap();
        let header = CameraHeader {
            seq: 7,
            stamp_ns: 70,
            exposed: 70,
            delivered: 90,
            width: 1024,
            height: 1024,
            stride: 1024,
            encoding: MONO8,
        };
        assert_eq!(send_frame(&publisher, header, |i| (i % 251) as u8).unwrap(), 1);
        let frame = sub.receive().unwrap().expect("a frame");
        assert_eq!(*frame.user_header(), header);
        assert_eq!(frame.payload().len(), FRAME_BYTES);
        assert!(frame.payload().iter().enumerate().all(|(i, b)| *b == (i % 251) as u8));
        // A frame the topic cannot carry is refused, not cut.
        let big = vec![0u8; FRAME_BYTES + 1];
        assert_eq!(
            send_pixels(&publisher, header, &big),
            Err(format!(
                "a frame of {} bytes does not fit the camera topic's {FRAME_BYTES}",
                FRAME_BYTES + 1
            ))
        );
        assert!(sub.receive().unwrap().is_none());
        assert_eq!(send_pixels(&publisher, header, &big[..64]), Ok(1));
        assert_eq!(sub.receive().unwrap().expect("a small frame").payload().len(), 64);
    }
}
