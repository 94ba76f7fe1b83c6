//! ISO-TP: ISO 15765-2:2016's transport protocol on classic CAN, one
//! connection (a request ID in, a response ID out), sans-IO and bounded.
//!
//! Single, first, consecutive and flow-control frames (clause 9.6); a
//! message of up to [`MAX_MESSAGE`] bytes (12-bit FF_DL) in a fixed buffer of
//! `N` bytes; block size and STmin honoured in both directions; the N_Bs
//! and N_Cr timeouts (9.8.2); FC.WAIT up to N_WFTmax; frames padded to 8
//! bytes (10.4.2.1). The layer reads no clock: [`IsoTp::on_frame`] takes a
//! frame with the time it arrived, [`IsoTp::poll`] gives the frame to send
//! at a time, and [`IsoTp::deadline_us`] says when to poll next.
//!
//! Hostile input is ignored or ends the reception, as the clause for the
//! case says; nothing indexes out of range and nothing panics.
use heapless::Vec;

/// The largest message: FF_DL's 12 bits. The escape sequence's 32-bit
/// lengths (FF_DL = 0, 9.6.3.1) are refused with FC.OVFLW.
pub const MAX_MESSAGE: usize = 4095;

/// The padding byte (10.4.2.1 leaves it open; 0xCC is what can-isotp and
/// the kernel's `isotpsend -p` use by default among benches).
pub const PADDING: u8 = 0xCC;

/// The connection's parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Config {
    /// Block size this receiver asks for (0: no further flow control).
    pub block_size: u8,
    /// STmin this receiver asks for, as FC's byte (0x00-0x7F ms, 0xF1-0xF9 100-900 µs).
    pub st_min: u8,
    /// N_Bs: how long the sender waits for a flow control, ms.
    pub n_bs_ms: u32,
    /// N_Cr: how long the receiver waits for the next consecutive frame, ms.
    pub n_cr_ms: u32,
    /// N_WFTmax: FC.WAIT frames accepted in a row before the sender gives up.
    pub max_wait_frames: u8,
}

impl Default for Config {
    /// 1000 ms for N_Bs and N_Cr (ISO 15765-2's timeout values, Table 16),
    /// block size 0 and STmin 0 (the sender may send at once), 10 FC.WAITs.
    fn default() -> Self {
        Config { block_size: 0, st_min: 0, n_bs_ms: 1000, n_cr_ms: 1000, max_wait_frames: 10 }
    }
}

/// Why a transfer ended without its message (the N_Result of 8.3.6).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TpError {
    /// N_TIMEOUT_Bs: no flow control within N_Bs.
    TimeoutBs,
    /// N_TIMEOUT_Cr: no consecutive frame within N_Cr.
    TimeoutCr,
    /// N_WRONG_SN: a consecutive frame out of sequence.
    WrongSequence,
    /// N_INVALID_FS: a flow control with a flow status that is not 0-2.
    InvalidFlowStatus,
    /// N_WFT_OVRN: more FC.WAIT than N_WFTmax.
    WaitOverrun,
    /// N_BUFFER_OVFLW: the peer cannot take the message (FC.OVFLW received),
    /// or this receiver could not (FC.OVFLW sent).
    Overflow,
}

/// What a received frame completed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Indication {
    /// A whole message is in [`IsoTp::message`].
    Message,
    /// A reception ended without its message.
    RxFailed(TpError),
    /// The message being sent ended without reaching the peer.
    TxFailed(TpError),
}

/// Why a message could not be sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SendError {
    /// A message is still being sent.
    Busy,
    /// Empty, or longer than the buffer (or [`MAX_MESSAGE`]).
    Length,
}

/// A frame to put on the bus: always 8 bytes, padded.
pub type Frame = [u8; 8];

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Rx {
    Idle,
    /// A multi-frame message: its length, the next SN, the CFs left in the
    /// block (None: no more FC), and when the next CF is due by.
    Receiving {
        len: usize,
        next_sn: u8,
        block_left: Option<u8>,
        by_us: u64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Tx {
    Idle,
    /// The single frame or the first frame is to go.
    Start,
    /// Waiting for a flow control until `by_us`; `waits` FC.WAIT seen; the
    /// SN the next CF will carry (9.6.4.3: it runs on across blocks).
    AwaitFc {
        by_us: u64,
        waits: u8,
        next_sn: u8,
    },
    /// Consecutive frames: the next SN, the CFs left in the block (None:
    /// all), the earliest time of the next one, the peer's STmin.
    Sending {
        next_sn: u8,
        block_left: Option<u8>,
        at_us: u64,
        st_min_us: u32,
    },
}

/// One ISO-TP connection: an `N`-byte buffer for the messages it receives
/// and a `T`-byte one for those it sends (a server's requests are short,
/// its responses long).
pub struct IsoTp<const N: usize, const T: usize = N> {
    cfg: Config,
    rx: Rx,
    rx_buf: Vec<u8, N>,
    /// A flow control this receiver owes the sender.
    fc_due: Option<Frame>,
    tx: Tx,
    tx_buf: Vec<u8, T>,
    tx_pos: usize,
    /// When the last CF went: STmin holds across a block's flow control too.
    last_cf_us: Option<u64>,
}

/// STmin's byte as µs (9.6.5.4); a reserved value as the longest, 127 ms
/// (9.6.5.5: "the sender shall use 0x7F").
pub fn st_min_us(raw: u8) -> u32 {
    match raw {
        0x00..=0x7F => u32::from(raw) * 1000,
        0xF1..=0xF9 => u32::from(raw - 0xF0) * 100,
        _ => 127_000,
    }
}

fn padded(bytes: &[u8]) -> Frame {
    let mut f = [PADDING; 8];
    for (d, s) in f.iter_mut().zip(bytes) {
        *d = *s;
    }
    f
}

impl<const N: usize, const T: usize> IsoTp<N, T> {
    /// An idle connection.
    pub const fn new(cfg: Config) -> Self {
        IsoTp {
            cfg,
            rx: Rx::Idle,
            rx_buf: Vec::new(),
            fc_due: None,
            tx: Tx::Idle,
            tx_buf: Vec::new(),
            tx_pos: 0,
            last_cf_us: None,
        }
    }

    /// The message the last [`Indication::Message`] completed.
    pub fn message(&self) -> &[u8] {
        &self.rx_buf
    }

    /// Whether a message is being sent.
    pub fn sending(&self) -> bool {
        self.tx != Tx::Idle
    }

    /// Whether a multi-frame message is being received.
    pub fn receiving(&self) -> bool {
        self.rx != Rx::Idle
    }

    fn largest(&self) -> usize {
        N.min(MAX_MESSAGE)
    }

    /// The send buffer, emptied, to build the next message in place (no
    /// second copy of a long response); [`IsoTp::commit_send`] sends it.
    pub fn send_buffer(&mut self) -> Result<&mut Vec<u8, T>, SendError> {
        if self.tx != Tx::Idle {
            return Err(SendError::Busy);
        }
        self.tx_buf.clear();
        Ok(&mut self.tx_buf)
    }

    /// The message received and the emptied send buffer, together: a
    /// server builds its response beside the request it answers.
    pub fn request_and_send_buffer(&mut self) -> Result<(&[u8], &mut Vec<u8, T>), SendError> {
        if self.tx != Tx::Idle {
            return Err(SendError::Busy);
        }
        self.tx_buf.clear();
        Ok((&self.rx_buf, &mut self.tx_buf))
    }

    /// Sends what [`IsoTp::send_buffer`] was given.
    pub fn commit_send(&mut self) -> Result<(), SendError> {
        if self.tx != Tx::Idle {
            return Err(SendError::Busy);
        }
        if self.tx_buf.is_empty() || self.tx_buf.len() > MAX_MESSAGE {
            return Err(SendError::Length);
        }
        self.tx_pos = 0;
        self.last_cf_us = None;
        self.tx = Tx::Start;
        Ok(())
    }

    /// Queues a message to send (a single frame up to 7 bytes, else a
    /// first frame and consecutive frames as the peer's flow control lets).
    pub fn send(&mut self, payload: &[u8]) -> Result<(), SendError> {
        if self.tx != Tx::Idle {
            return Err(SendError::Busy);
        }
        if payload.is_empty() || payload.len() > T.min(MAX_MESSAGE) {
            return Err(SendError::Length);
        }
        self.tx_buf.clear();
        self.tx_buf.extend_from_slice(payload).map_err(|_| SendError::Length)?;
        self.tx_pos = 0;
        self.last_cf_us = None;
        self.tx = Tx::Start;
        Ok(())
    }

    /// Drops the message being sent.
    pub fn cancel_send(&mut self) {
        self.tx = Tx::Idle;
    }

    /// A frame that arrived on the request ID at `now_us`, any length, any
    /// bytes. `functional`: it came on the functional ID, where only
    /// single frames are accepted (9.6.2: multi-frame is physical only).
    pub fn on_frame(&mut self, now_us: u64, data: &[u8], functional: bool) -> Option<Indication> {
        let pci = *data.first()?;
        match pci >> 4 {
            0 => self.on_single(data, pci & 0x0F),
            1 if !functional => self.on_first(now_us, data),
            2 if !functional => self.on_consecutive(now_us, data, pci & 0x0F),
            3 if !functional => self.on_flow_control(now_us, data),
            // 9.6.1: an unknown N_PCI type is ignored
            _ => None,
        }
    }

    fn on_single(&mut self, data: &[u8], len: u8) -> Option<Indication> {
        let len = usize::from(len);
        // 9.6.2.2: SF_DL 0, or more than the frame holds, is ignored
        let payload = data.get(1..1 + len).filter(|_| (1..=7).contains(&len))?;
        // 9.8.3 (Table 18): a SF during a reception ends that one (its
        // N_UNEXP_PDU is not reported over the new message) and is taken
        self.rx = Rx::Idle;
        self.rx_buf.clear();
        if self.rx_buf.extend_from_slice(payload).is_err() {
            return Some(Indication::RxFailed(TpError::Overflow));
        }
        Some(Indication::Message)
    }

    fn on_first(&mut self, now_us: u64, data: &[u8]) -> Option<Indication> {
        let (b0, b1) = (*data.first()?, *data.get(1)?);
        let len = usize::from(b0 & 0x0F) << 8 | usize::from(b1);
        // 9.6.3.2: FF_DL below 8 on classic CAN is ignored; a frame that is
        // not whole (a first frame is 8 bytes) too
        if (1..8).contains(&len) || data.len() < 8 {
            return None;
        }
        self.rx = Rx::Idle;
        self.rx_buf.clear();
        // FF_DL = 0: the escape sequence, a 32-bit length above 4095
        if len == 0 || len > self.largest() {
            self.fc_due = Some(padded(&[0x32, 0, 0]));
            return Some(Indication::RxFailed(TpError::Overflow));
        }
        if self.rx_buf.extend_from_slice(data.get(2..8)?).is_err() {
            return Some(Indication::RxFailed(TpError::Overflow));
        }
        let block_left = (self.cfg.block_size > 0).then_some(self.cfg.block_size);
        self.rx = Rx::Receiving { len, next_sn: 1, block_left, by_us: now_us + u64::from(self.cfg.n_cr_ms) * 1000 };
        self.fc_due = Some(padded(&[0x30, self.cfg.block_size, self.cfg.st_min]));
        None
    }

    fn on_consecutive(&mut self, now_us: u64, data: &[u8], sn: u8) -> Option<Indication> {
        // 9.8.3: a CF outside a reception is ignored
        let Rx::Receiving { len, next_sn, block_left, .. } = self.rx else { return None };
        if sn != next_sn {
            self.rx = Rx::Idle;
            self.rx_buf.clear();
            return Some(Indication::RxFailed(TpError::WrongSequence));
        }
        let want = len.saturating_sub(self.rx_buf.len()).min(7);
        let Some(part) = data.get(1..1 + want) else {
            // a CF shorter than its share: not a frame of this message
            return None;
        };
        if self.rx_buf.extend_from_slice(part).is_err() {
            self.rx = Rx::Idle;
            return Some(Indication::RxFailed(TpError::Overflow));
        }
        if self.rx_buf.len() >= len {
            self.rx = Rx::Idle;
            return Some(Indication::Message);
        }
        let by_us = now_us + u64::from(self.cfg.n_cr_ms) * 1000;
        let block_left = match block_left {
            Some(1) => {
                // the block is done: the next flow control
                self.fc_due = Some(padded(&[0x30, self.cfg.block_size, self.cfg.st_min]));
                Some(self.cfg.block_size)
            }
            Some(n) => Some(n - 1),
            None => None,
        };
        self.rx = Rx::Receiving { len, next_sn: (next_sn + 1) & 0x0F, block_left, by_us };
        None
    }

    fn on_flow_control(&mut self, now_us: u64, data: &[u8]) -> Option<Indication> {
        // 9.8.3: a FC while not waiting for one is ignored
        let Tx::AwaitFc { waits, next_sn, .. } = self.tx else { return None };
        let (fs, bs, st) = (*data.first()? & 0x0F, *data.get(1)?, *data.get(2)?);
        match fs {
            0 => {
                let st_min_us = st_min_us(st);
                let at_us = self.last_cf_us.map_or(now_us, |t| now_us.max(t + u64::from(st_min_us)));
                self.tx = Tx::Sending { next_sn, block_left: (bs > 0).then_some(bs), at_us, st_min_us };
                None
            }
            1 if waits < self.cfg.max_wait_frames => {
                self.tx = Tx::AwaitFc { by_us: now_us + u64::from(self.cfg.n_bs_ms) * 1000, waits: waits + 1, next_sn };
                None
            }
            1 => self.fail_tx(TpError::WaitOverrun),
            2 => self.fail_tx(TpError::Overflow),
            _ => self.fail_tx(TpError::InvalidFlowStatus),
        }
    }

    fn fail_tx(&mut self, e: TpError) -> Option<Indication> {
        self.tx = Tx::Idle;
        Some(Indication::TxFailed(e))
    }

    /// The frame to send at `now_us`, if one is due: a flow control this
    /// receiver owes first, then the message's next frame.
    pub fn poll(&mut self, now_us: u64) -> Option<Frame> {
        if let Some(fc) = self.fc_due.take() {
            return Some(fc);
        }
        match self.tx {
            Tx::Start => Some(self.start_frame(now_us)),
            Tx::Sending { next_sn, block_left, at_us, st_min_us } if now_us >= at_us => {
                let from = self.tx_pos;
                let to = (from + 7).min(self.tx_buf.len());
                let mut bytes = [0u8; 8];
                bytes[0] = 0x20 | next_sn;
                for (d, s) in bytes.iter_mut().skip(1).zip(self.tx_buf.get(from..to).unwrap_or(&[])) {
                    *d = *s;
                }
                self.tx_pos = to;
                self.last_cf_us = Some(now_us);
                let n = 1 + to - from;
                self.tx = if to >= self.tx_buf.len() {
                    Tx::Idle
                } else if block_left == Some(1) {
                    Tx::AwaitFc {
                        by_us: now_us + u64::from(self.cfg.n_bs_ms) * 1000,
                        waits: 0,
                        next_sn: (next_sn + 1) & 0x0F,
                    }
                } else {
                    Tx::Sending {
                        next_sn: (next_sn + 1) & 0x0F,
                        block_left: block_left.map(|b| b - 1),
                        at_us: now_us + u64::from(st_min_us),
                        st_min_us,
                    }
                };
                Some(padded(bytes.get(..n).unwrap_or(&bytes)))
            }
            _ => None,
        }
    }

    /// The frame [`IsoTp::poll`] gave went on the bus at `now_us` (after the
    /// device took it): STmin counts from then, so that a frame the device
    /// sent late does not bring the next one closer than STmin on the bus
    /// (9.6.5.4: the time between two consecutive frames as sent).
    pub fn frame_sent(&mut self, now_us: u64) {
        if let Some(t) = self.last_cf_us.as_mut()
            && now_us > *t
        {
            let late = now_us - *t;
            *t = now_us;
            if let Tx::Sending { at_us, .. } = &mut self.tx {
                *at_us += late;
            }
        }
    }

    fn start_frame(&mut self, now_us: u64) -> Frame {
        let len = self.tx_buf.len();
        if len <= 7 {
            self.tx = Tx::Idle;
            self.tx_pos = len;
            let mut bytes = [0u8; 8];
            bytes[0] = len as u8;
            for (d, s) in bytes.iter_mut().skip(1).zip(self.tx_buf.iter()) {
                *d = *s;
            }
            return padded(bytes.get(..1 + len).unwrap_or(&bytes));
        }
        let mut f = [0u8; 8];
        f[0] = 0x10 | (len >> 8) as u8 & 0x0F;
        f[1] = len as u8;
        for (d, s) in f.iter_mut().skip(2).zip(self.tx_buf.iter()) {
            *d = *s;
        }
        self.tx_pos = 6;
        self.tx = Tx::AwaitFc { by_us: now_us + u64::from(self.cfg.n_bs_ms) * 1000, waits: 0, next_sn: 1 };
        f
    }

    /// The timeouts due at `now_us`: N_Bs for the sender, N_Cr for the
    /// receiver (9.8.2), each ending its transfer.
    pub fn check_timeouts(&mut self, now_us: u64) -> Option<Indication> {
        if let Rx::Receiving { by_us, .. } = self.rx
            && now_us >= by_us
        {
            self.rx = Rx::Idle;
            self.rx_buf.clear();
            return Some(Indication::RxFailed(TpError::TimeoutCr));
        }
        if let Tx::AwaitFc { by_us, .. } = self.tx
            && now_us >= by_us
        {
            return self.fail_tx(TpError::TimeoutBs);
        }
        None
    }

    /// When something is next due (a frame to send, a timeout), µs; None
    /// while idle.
    pub fn deadline_us(&self) -> Option<u64> {
        let tx = match self.tx {
            Tx::Start => Some(0),
            Tx::AwaitFc { by_us, .. } => Some(by_us),
            Tx::Sending { at_us, .. } => Some(at_us),
            Tx::Idle => None,
        };
        let fc = self.fc_due.map(|_| 0);
        let rx = match self.rx {
            Rx::Receiving { by_us, .. } => Some(by_us),
            Rx::Idle => None,
        };
        [tx, fc, rx].into_iter().flatten().min()
    }
}
