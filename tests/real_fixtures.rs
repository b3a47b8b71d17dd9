//! Real third-party captures and bags (../shared/fixtures/MANIFEST.md).

use physquant::capture::decode::{self, MessageKind};
use physquant::capture::{Capture, CaptureError, CaptureOptions};
use physquant::inspect;
use physquant::mcapio::McapSource;

#[test]
fn realsense_d435_decodes_color_and_metric_depth_with_both_intrinsics() {
    let path = crate::common::fixtures().join("ros2/realsense_d435/rs_d435_ros2.mcap");
    let cap = Capture::open(&path, &CaptureOptions::default()).expect("opens as a capture");
    assert_eq!(
        cap.roles.color.as_deref(),
        Some("/device_0/sensor_1/Color_0/image/data")
    );
    assert_eq!(
        cap.roles.depth.as_deref(),
        Some("/device_0/sensor_0/Depth_0/image/data")
    );
    assert_eq!(cap.frame_count(), 1);
    let f = cap.load_frame(0).expect("frame 0 decodes");
    assert_eq!(f.color.dimensions(), (640, 480));
    assert_eq!((f.depth.width, f.depth.height), (640, 480));
    // Each sensor keeps its own calibration.
    assert!((f.color_k.fx - 613.204).abs() < 1e-2, "{:?}", f.color_k);
    assert!((f.color_k.fy - 613.419).abs() < 1e-2);
    assert!((f.color_k.cx - 319.939).abs() < 1e-2);
    assert!((f.color_k.cy - 239.183).abs() < 1e-2);
    assert!((f.depth_k.fx - 390.431).abs() < 1e-2, "{:?}", f.depth_k);
    assert!((f.depth_k.cx - 331.388).abs() < 1e-2);
    assert!((f.depth_k.cy - 242.187).abs() < 1e-2);
    // Depth is in metres (mono16 millimetres scaled): a room-scale scene.
    let mut valid: Vec<f32> = f.depth.data.iter().copied().filter(|d| *d > 0.0).collect();
    assert!(valid.len() > 100_000, "{} valid depth pixels", valid.len());
    valid.sort_by(f32::total_cmp);
    let median = valid[valid.len() / 2];
    assert!((0.2..5.0).contains(&median), "median depth {median} m");
    // Registered into color pixels (no extrinsic in the file: shared optical centre).
    let reg = f.depth_in_color();
    assert_eq!((reg.width, reg.height), (640, 480));
    assert!(reg.valid_fraction() > 0.3);
}

#[test]
fn rosbags_rs_camera_info_decodes_and_bad_images_fail_one_by_one() {
    let path = crate::common::fixtures().join("ros2/rosbags_rs/test_bag_mcap.mcap");
    let src = McapSource::open(&path).expect("opens");
    assert!(src.warnings().is_empty(), "{:?}", src.warnings());
    let topic = |name: &str| src.channel_by_topic(name).expect(name).id;

    let info = src.channel_messages(topic("/test/sensor_msgs/camera_info"));
    assert_eq!(info.len(), 2);
    for loc in info {
        let m = src.read(loc).unwrap();
        let cam = decode::decode_camera(MessageKind::RosCameraInfo, &m.data).unwrap();
        assert_eq!(
            (cam.k.fx, cam.k.fy, cam.k.cx, cam.k.cy),
            (525.0, 525.0, 320.0, 240.0)
        );
        assert_eq!((cam.k.width, cam.k.height), (640, 480));
        assert_eq!(cam.distortion_model, "plumb_bob");
        assert_eq!(cam.distortion, vec![0.1, -0.2, 0.001, 0.002, 0.0]);
    }
    let images = src.channel_messages(topic("/test/sensor_msgs/image"));
    assert_eq!(images.len(), 2);
    for loc in images {
        let m = src.read(loc).unwrap();
        let err = decode::decode_image(MessageKind::RosImage, &m.data).unwrap_err();
        assert!(matches!(err, decode::MessageError::Invalid(_)), "{err:?}");
        let err = err.to_string();
        assert!(err.contains("921600") && err.contains("has 30"), "{err}");
    }
    let jpegs = src.channel_messages(topic("/test/sensor_msgs/compressed_image"));
    assert_eq!(jpegs.len(), 2);
    for loc in jpegs {
        let m = src.read(loc).unwrap();
        let err = decode::decode_image(MessageKind::RosCompressedImage, &m.data)
            .unwrap_err()
            .to_string();
        assert!(err.contains("10 bytes"), "{err}");
    }
    // The rest of the file still reads: every message (94 topics, two messages each).
    assert_eq!(src.messages().len(), 188);
    for loc in src.messages() {
        src.read(loc).expect("every message reads");
    }
    let tf = src.channel_messages(topic("/test/tf2_msgs/tf_message"));
    let t = decode::decode_transforms(MessageKind::RosTfMessage, &src.read(&tf[0]).unwrap().data)
        .unwrap();
    assert!(!t.is_empty());
    // inspect --check reports exactly the four bad messages.
    let report = inspect::inspect(&path, &Default::default(), true).unwrap();
    let bad: Vec<_> = report
        .warnings
        .iter()
        .filter(|w| w.code == physquant::contracts::WarningCode::BadMessage)
        .collect();
    assert_eq!(bad.len(), 4, "{bad:?}");
    assert!(bad.iter().all(|w| w.message.contains("/test/sensor_msgs/")));
    let checks = report.check.unwrap();
    let cam = checks
        .iter()
        .find(|c| c.topic == "/test/sensor_msgs/camera_info")
        .unwrap();
    assert_eq!((cam.decoded, cam.failed), (2, 0));
}

#[test]
fn rosbag2_bags_are_listed_and_are_not_captures() {
    let dir = crate::common::fixtures().join("ros2/rosbag2");
    let cases = [
        (
            "cdr_test/cdr_test_0.mcap",
            vec!["/array_topic", "/test_topic"],
        ),
        (
            "talker/talker.mcap",
            vec!["/parameter_events", "/rosout", "/topic"],
        ),
        (
            "bag_with_topics_and_service_events/bag_with_topics_and_service_events.mcap",
            vec![
                "/events/write_split",
                "/test_service1/_service_event",
                "/test_topic1",
            ],
        ),
    ];
    for (file, expected) in cases {
        let path = dir.join(file);
        let report = inspect::inspect(&path, &Default::default(), false).unwrap();
        let topics: Vec<&str> = report.topics.iter().map(|t| t.topic.as_str()).collect();
        for t in expected {
            assert!(topics.contains(&t), "{file}: {t} missing from {topics:?}");
        }
        assert!(report.warnings.is_empty(), "{file}: {:?}", report.warnings);
        assert!(report.roles.color.is_none() && report.roles.depth.is_none());
        let err = Capture::open(&path, &CaptureOptions::default()).unwrap_err();
        assert!(matches!(err, CaptureError::Roles(_)));
        let msg = err.to_string();
        assert!(msg.contains("no color or depth image topic"), "{msg}");
        assert!(
            msg.contains(file.rsplit('/').next().unwrap()),
            "names the file: {msg}"
        );
    }
}

#[test]
fn rosbags_rs_bag_is_not_a_capture_and_says_why() {
    let path = crate::common::fixtures().join("ros2/rosbags_rs/test_bag_mcap.mcap");
    let msg = Capture::open(&path, &CaptureOptions::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("no depth image topic"), "{msg}");
    assert!(msg.contains("--depth-topic"), "{msg}");
}
