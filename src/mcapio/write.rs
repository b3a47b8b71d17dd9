//! Writing MCAP files the way physquant writes all of them: Foxglove schemas (protobuf) or
//! JSON channels, zstd chunks, message indexes and a summary, so that Foxglove, Rerun and
//! `physquant inspect` open them and random access works.
//!
//! Output goes to `NAME.partial` and is renamed into place by [`McapOut::finish`], so an
//! interrupted run never leaves a file that looks complete.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use foxglove::Encode;

/// Target uncompressed chunk size: about one high-resolution frame, so that sampling a frame
/// decompresses little else.
pub const CHUNK_BYTES: u64 = 1024 * 1024;

pub struct McapOut {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    path: PathBuf,
    partial: PathBuf,
    schemas: BTreeMap<String, u16>,
    channels: BTreeMap<String, u16>,
    sequences: BTreeMap<u16, u32>,
    buf: Vec<u8>,
}

impl McapOut {
    pub fn create(path: impl AsRef<Path>) -> anyhow::Result<Self> {
        let path = path.as_ref().to_path_buf();
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create the folder {}", dir.display()))?;
        }
        let mut partial = path.clone().into_os_string();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        let file = File::create(&partial)
            .with_context(|| format!("cannot create {}", partial.display()))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            .library(concat!("physquant ", env!("CARGO_PKG_VERSION")))
            .compression_threads(0)
            .create(BufWriter::with_capacity(1 << 20, file))
            .with_context(|| format!("cannot start an MCAP file at {}", partial.display()))?;
        Ok(Self {
            writer: Some(writer),
            path,
            partial,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            sequences: BTreeMap::new(),
            buf: Vec::new(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn writer(&mut self) -> anyhow::Result<&mut mcap::Writer<BufWriter<File>>> {
        self.writer
            .as_mut()
            .context("the MCAP writer was already finished")
    }

    fn schema_id(&mut self, name: &str, encoding: &str, data: &[u8]) -> anyhow::Result<u16> {
        if let Some(id) = self.schemas.get(name) {
            return Ok(*id);
        }
        let id = self.writer()?.add_schema(name, encoding, data)?;
        self.schemas.insert(name.to_owned(), id);
        Ok(id)
    }

    /// A channel carrying the Foxglove message type `T` (protobuf).
    pub fn channel<T: Encode>(&mut self, topic: &str) -> anyhow::Result<u16> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let schema = T::get_schema().context("Foxglove message type without a schema")?;
        let schema_id = self.schema_id(&schema.name, &schema.encoding, &schema.data)?;
        let encoding = T::get_message_encoding();
        let id = self
            .writer()?
            .add_channel(schema_id, topic, &encoding, &BTreeMap::new())?;
        self.channels.insert(topic.to_owned(), id);
        Ok(id)
    }

    /// A channel with a schema given as stored (for copying channels between files).
    pub fn raw_channel(
        &mut self,
        topic: &str,
        schema: Option<(&str, &str, &[u8])>,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> anyhow::Result<u16> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let schema_id = match schema {
            Some((name, encoding, data)) => self.schema_id(name, encoding, data)?,
            None => 0,
        };
        let id = self
            .writer()?
            .add_channel(schema_id, topic, message_encoding, metadata)?;
        self.channels.insert(topic.to_owned(), id);
        Ok(id)
    }

    /// A JSON channel with a named JSON schema (`jsonschema` encoding).
    pub fn json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        json_schema: &str,
    ) -> anyhow::Result<u16> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let schema_id = self.schema_id(schema_name, "jsonschema", json_schema.as_bytes())?;
        let id = self
            .writer()?
            .add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        self.channels.insert(topic.to_owned(), id);
        Ok(id)
    }

    /// Writes a Foxglove message.
    pub fn write<T: Encode>(
        &mut self,
        channel: u16,
        log_time_ns: u64,
        msg: &T,
    ) -> anyhow::Result<()>
    where
        T::Error: std::error::Error + Send + Sync + 'static,
    {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        if let Some(n) = msg.encoded_len() {
            buf.reserve(n);
        }
        msg.encode(&mut buf).context("cannot encode a message")?;
        let res = self.write_raw(channel, log_time_ns, &buf);
        self.buf = buf;
        res
    }

    /// Writes a JSON message.
    pub fn write_json<T: serde::Serialize>(
        &mut self,
        channel: u16,
        log_time_ns: u64,
        msg: &T,
    ) -> anyhow::Result<()> {
        let bytes = serde_json::to_vec(msg)?;
        self.write_raw(channel, log_time_ns, &bytes)
    }

    pub fn write_raw(&mut self, channel: u16, log_time_ns: u64, data: &[u8]) -> anyhow::Result<()> {
        let seq = self.sequences.entry(channel).or_insert(0);
        *seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.writer()?
            .write_to_known_channel(&header, data)
            .context("cannot write a message")?;
        Ok(())
    }

    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> anyhow::Result<()> {
        self.writer()?.write_metadata(&mcap::records::Metadata {
            name: name.to_owned(),
            metadata: values,
        })?;
        Ok(())
    }

    /// An attachment (a file carried in the MCAP, such as a ground-truth image).
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        log_time_ns: u64,
        data: &[u8],
    ) -> anyhow::Result<()> {
        self.writer()?
            .attach(&mcap::Attachment {
                log_time: log_time_ns,
                create_time: log_time_ns,
                name: name.to_owned(),
                media_type: media_type.to_owned(),
                data: std::borrow::Cow::Borrowed(data),
            })
            .with_context(|| format!("cannot write the attachment {name}"))?;
        Ok(())
    }

    /// Writes the summary and moves the file into place.
    pub fn finish(mut self) -> anyhow::Result<PathBuf> {
        let mut writer = self.writer.take().context("already finished")?;
        writer
            .finish()
            .with_context(|| format!("cannot finish {}", self.partial.display()))?;
        let inner = writer.into_inner();
        let file = inner.into_inner().map_err(|e| {
            anyhow::anyhow!("cannot flush {}: {}", self.partial.display(), e.error())
        })?;
        file.sync_all().ok();
        std::fs::rename(&self.partial, &self.path).with_context(|| {
            format!(
                "cannot move {} to {}",
                self.partial.display(),
                self.path.display()
            )
        })?;
        Ok(self.path.clone())
    }
}

impl Drop for McapOut {
    fn drop(&mut self) {
        if self.writer.is_some() {
            // Not finished: do not leave a partial file behind.
            drop(self.writer.take());
            std::fs::remove_file(&self.partial).ok();
        }
    }
}
